"""Per-map path ratio to greedy of every CSV in this folder (python3 table.py > table.md).

Each CSV is an ``episodes.csv`` of ``frontier4d evaluate`` on the 24 validation maps (HouseExpo *train*
maps, 4 starts each, seed 200). The ratio of a map is the policy's mean path over greedy's mean path on
that map, over the episodes that reached 95%; the table gives its mean over the maps (+- its standard
error) and on how many maps the policy was shorter than greedy. The last column pairs the episodes
with ``dtour``'s from the same starts: the mean over the maps of the policy's mean path over dtour's
(+- its standard error), over the starts both finished.
"""

import csv
import math
import sys
from collections import defaultdict
from pathlib import Path

here = Path(__file__).resolve().parent


def paths(f: Path) -> dict[str, list[float]]:
    by_map = defaultdict(list)
    for r in csv.DictReader(open(f, newline="")):
        if r["success"] == "1":
            by_map[r["map"]].append(float(r["path_length_m"]))
    return by_map


def by_start(f: Path) -> dict[tuple[str, str], float]:
    return {
        (r["map"], r["trial"]): float(r["path_length_m"])
        for r in csv.DictReader(open(f, newline=""))
        if r["success"] == "1"
    }


def mean_se(xs: list[float]) -> tuple[float, float]:
    n = len(xs)
    mean = sum(xs) / n
    return mean, math.sqrt(sum((x - mean) ** 2 for x in xs) / n) / math.sqrt(n)


def paired_to_dtour(f: Path, dtour: dict[tuple[str, str], float]) -> str:
    mine = by_start(f)
    per_map = defaultdict(list)
    for k in sorted(set(mine) & set(dtour)):
        per_map[k[0]].append(mine[k] / dtour[k])
    if not per_map:
        return "-"
    mean, se = mean_se([sum(v) / len(v) for v in per_map.values()])
    return f"{mean:.3f} (+- {se:.3f})"


def main() -> None:
    greedy = paths(here / "greedy.csv")
    dtour = by_start(here / "dtour.csv")
    print(
        "| run | episodes at 95% | mean ratio to greedy (maps) | shorter than greedy on "
        "| paired ratio to dtour |"
    )
    print("|---|---|---|---|---|")
    for f in sorted(here.glob("*.csv")):
        if f.stem == "greedy":
            continue
        p = paths(f)
        ratios = [
            (sum(v) / len(v)) / (sum(greedy[m]) / len(greedy[m])) for m, v in sorted(p.items()) if greedy.get(m)
        ]
        n = len(ratios)
        mean, se = mean_se(ratios)
        n_ok = sum(len(v) for v in p.values())
        n_all = sum(1 for _ in csv.DictReader(open(f, newline="")))
        wins = sum(r < 1 for r in ratios)
        pair = paired_to_dtour(f, dtour)
        row = f"| `{f.stem}` | {n_ok}/{n_all} | {mean:.3f} (+- {se:.3f}, {n} maps) | {wins} of {n} maps"
        print(f"{row} | {pair} |")


if __name__ == "__main__":
    sys.exit(main())
