"""Print the README's comparison table from an evaluation's ``summary.csv``.

Usage: ``python3 docs/results/readme_table.py docs/results/houseexpo4/summary.csv [POLICIES]``; POLICIES
is a comma-separated column order (default dgcnn,weight,greedy,tour,dtour,ctour,stour,cost,random,cnn).
Each cell is the mean path at 95% (min, variance; successes / trials); the last row averages the per-map
means and gives the mean of the per-map ratios to greedy's mean (as ``summary.md`` does). Standard
library only.
"""

import csv
import sys


def cell(r: dict, means: list[float]) -> str:
    ns, n = int(r["n_success"]), int(r["n"])
    if not r["mean_path_m"]:
        return f"— (0/{n}; explored {float(r['mean_explored_ratio']):.2f})"
    mp = float(r["mean_path_m"])
    means.append(mp)
    var = f", var {float(r['var_path_m']):.0f}" if r["var_path_m"] else ""
    return f"{mp:.1f} (min {float(r['min_path_m']):.1f}{var}; {ns}/{n})"


def main(path: str, policies: list[str]) -> None:
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    maps = list(dict.fromkeys(r["map"] for r in rows))
    by = {(r["map"], r["policy"]): r for r in rows}
    means: dict[str, list[float]] = {p: [] for p in policies}
    print("| map | " + " | ".join(policies) + " |")
    print("|---|" + "---|" * len(policies))
    for m in maps:
        cells = [cell(by[(m, p)], means[p]) if (m, p) in by else "—" for p in policies]
        print(f"| `{m[:8]}` | " + " | ".join(cells) + " |")
    last = []
    for p in policies:
        if len(means[p]) == len(maps):
            mm = sum(means[p]) / len(maps)
            ratio = sum(a / g for a, g in zip(means[p], means["greedy"], strict=True)) / len(maps)
            last.append(f"{mm:.1f} ({ratio:.3f}x greedy)")
        else:
            last.append(f"— (95% reached on {len(means[p])} of {len(maps)} maps)")
    print(f"| mean of the {len(maps)} maps | " + " | ".join(last) + " |")


if __name__ == "__main__":
    order = sys.argv[2] if len(sys.argv) > 2 else "dgcnn,weight,greedy,tour,dtour,ctour,stour,cost,random,cnn"
    main(sys.argv[1], order.split(","))
