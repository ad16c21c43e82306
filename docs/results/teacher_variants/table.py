"""Per-map path ratio to greedy of every CSV in this folder (python3 table.py > table.md).

Each CSV is an ``episodes.csv`` of ``frontier4d evaluate`` on the 24 validation maps (HouseExpo *train*
maps, 4 starts each, seed 200). The ratio of a map is the policy's mean path over greedy's mean path on
that map, over the episodes that reached 95%; the table gives its mean over the maps (+- its standard
error) and on how many maps the policy was shorter than greedy.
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


def main() -> None:
    greedy = paths(here / "greedy.csv")
    print("| run | episodes at 95% | mean ratio to greedy (maps) | shorter than greedy on |")
    print("|---|---|---|---|")
    for f in sorted(here.glob("*.csv")):
        if f.stem == "greedy":
            continue
        p = paths(f)
        ratios = [
            (sum(v) / len(v)) / (sum(greedy[m]) / len(greedy[m])) for m, v in sorted(p.items()) if greedy.get(m)
        ]
        n = len(ratios)
        mean = sum(ratios) / n
        se = math.sqrt(sum((r - mean) ** 2 for r in ratios) / n) / math.sqrt(n)
        n_ok = sum(len(v) for v in p.values())
        n_all = sum(1 for _ in csv.DictReader(open(f, newline="")))
        wins = sum(r < 1 for r in ratios)
        print(f"| `{f.stem}` | {n_ok}/{n_all} | {mean:.3f} (+- {se:.3f}, {n} maps) | {wins} of {n} maps |")


if __name__ == "__main__":
    sys.exit(main())
