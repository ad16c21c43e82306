"""Two policies of team evaluations, paired by start: ``python -m frontier4d.team.compare DIR --policy A
--versus B [--versus-dir DIR_B]``.

For every team size, the (map, trial) starts where both ``A`` (in ``DIR/episodes.csv``) and ``B`` (in
``DIR_B``, default ``DIR``) reached the goal give ``A``'s makespan / ``B``'s (mean, standard error) and the
difference ``(A - B) / reference`` (the ``reference`` policy's one-robot makespan from the same start,
default ``stour``, looked up in either folder), with the starts where ``A`` is shorter, equal and longer.
Both evaluations must have run the same starts: the start poses of every pair are checked to agree.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from frontier4d.errors import ConfigError, Frontier4DError
from frontier4d.evaluation.records import markdown_table
from frontier4d.team.evaluate import TEAM_EPISODES_CSV, mean_se, read_team_episodes

Key = tuple[str, int, int]
"""(map, robots, trial)."""


def _makespans(rows: list[dict[str, str]], policy: str) -> dict[Key, tuple[float | None, tuple]]:
    out = {}
    for r in rows:
        if r["policy"] != policy:
            continue
        ok = r["success"] == "1" and r["makespan_m"] not in ("", None)
        start = tuple(round(float(r[c]), 6) for c in ("start_x_m", "start_y_m", "start_theta_rad"))
        out[(r["map"], int(r["robots"]), int(r["trial"]))] = (float(r["makespan_m"]) if ok else None, start)
    return out


def compare(
    rows: list[dict[str, str]],
    policy: str,
    versus: str,
    versus_rows: list[dict[str, str]] | None = None,
    reference: str = "stour",
) -> list[dict[str, Any]]:
    """One row per team size of ``policy`` (module docstring): ``pairs``, ``ratio`` / ``ratio_se``,
    ``diff_ref`` / ``diff_ref_se``, ``shorter`` / ``equal`` / ``longer``, and both policies' goal counts."""
    other = rows if versus_rows is None else versus_rows
    a, b = _makespans(rows, policy), _makespans(other, versus)
    if not a:
        raise ConfigError(f"no episode of policy {policy!r} in the evaluation")
    if not b:
        raise ConfigError(f"no episode of policy {versus!r} to compare with")
    ref = {**_makespans(other, reference), **_makespans(rows, reference)}
    out = []
    for k in sorted({key[1] for key in a}):
        keys = sorted(key for key in a if key[1] == k and key in b)
        for key in keys:
            if a[key][1] != b[key][1]:
                raise ConfigError(
                    f"{key[0]} trial {key[2]}: {policy} and {versus} started from other poses "
                    f"({a[key][1]} and {b[key][1]}); compare evaluations of the same starts (seed, trials)"
                )
        both = [key for key in keys if a[key][0] and b[key][0]]
        ratio = [a[key][0] / b[key][0] for key in both]
        single = {key: ref.get((key[0], 1, key[2]), (None,))[0] for key in both}
        diff = [(a[key][0] - b[key][0]) / single[key] for key in both if single[key]]
        r_mean, r_se = mean_se(ratio)
        d_mean, d_se = mean_se(diff)
        out.append(
            {
                "robots": k,
                "starts": len(keys),
                "goal": sum(a[key][0] is not None for key in keys),
                "versus_goal": sum(b[key][0] is not None for key in keys),
                "pairs": len(both),
                "ratio": r_mean,
                "ratio_se": r_se,
                "diff_ref": d_mean,
                "diff_ref_se": d_se,
                "shorter": sum(x < 1 - 1e-12 for x in ratio),
                "equal": sum(abs(x - 1) <= 1e-12 for x in ratio),
                "longer": sum(x > 1 + 1e-12 for x in ratio),
            }
        )
    return out


def _num(v: Any, se: Any = None) -> str:
    if v is None:
        return "-"
    return f"{v:.3f}" if se is None else f"{v:.3f} ± {se:.3f}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m frontier4d.team.compare", description=__doc__.split("\n")[0])
    p.add_argument("dir", help="a team evaluation folder (episodes.csv)")
    p.add_argument("--policy", required=True)
    p.add_argument("--versus", required=True)
    p.add_argument("--versus-dir", default=None, help="the folder of --versus's episodes (default: dir)")
    p.add_argument("--reference", default="stour", help="the one-robot policy of the difference column")
    args = p.parse_args(argv)
    try:
        paths = [Path(args.dir), Path(args.versus_dir or args.dir)]
        for d in paths:
            if not (d / TEAM_EPISODES_CSV).is_file():
                raise ConfigError(f"{d} holds no {TEAM_EPISODES_CSV} of a team evaluation")
        rows = read_team_episodes(paths[0] / TEAM_EPISODES_CSV)
        other = read_team_episodes(paths[1] / TEAM_EPISODES_CSV) if args.versus_dir else None
        table = compare(rows, args.policy, args.versus, other, args.reference)
    except Frontier4DError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    head = [
        "robots",
        "starts",
        f"goal {args.policy} / {args.versus}",
        "pairs",
        f"makespan {args.policy} / {args.versus}",
        f"({args.policy} - {args.versus}) / {args.reference} (1 robot)",
        "shorter / equal / longer",
    ]
    body = [
        [
            str(r["robots"]),
            str(r["starts"]),
            f"{r['goal']} / {r['versus_goal']}",
            str(r["pairs"]),
            _num(r["ratio"], r["ratio_se"]),
            _num(r["diff_ref"], r["diff_ref_se"]),
            f"{r['shorter']} / {r['equal']} / {r['longer']}",
        ]
        for r in table
    ]
    print(markdown_table(head, body), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
