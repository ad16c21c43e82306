"""``frontier4d compare``: paired comparison of policies over the starts both finished."""

from __future__ import annotations

import argparse

from frontier4d.cli import path_arg
from frontier4d.errors import ConfigError
from frontier4d.evaluation.compare import (
    comparison_json,
    comparison_markdown,
    paired_comparison,
    per_map_markdown,
    read_rows,
)


def _run_compare(args: argparse.Namespace) -> int:

    policies = [p.strip() for p in args.policies.split(",") if p.strip()]
    if not policies:
        raise ConfigError("no policy given (e.g. --policies dgcnn,stour)")
    rows = read_rows(args.episodes)
    ref_rows = None if args.reference_from is None else read_rows(args.reference_from)
    ref_where = None if args.reference_from is None else str(args.reference_from)
    comps = [
        paired_comparison(rows, p, args.reference, ref_rows, str(args.episodes), ref_where) for p in policies
    ]
    if args.json:
        print(comparison_json(comps), end="")
        return 0
    print(comparison_markdown(comps), end="")
    if args.per_map:
        for c in comps:
            print(f"\n{c.policy} against {c.reference}, per map:\n\n{per_map_markdown(c)}", end="")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    c = sub.add_parser(
        "compare",
        help="paired comparison of policies over the starts both finished",
        description="Compare each of --policies with --reference start by start (same map, trial and start "
        "pose): per map the ratio of their summed paths over the starts both finished, its mean over the "
        "maps with a standard error, the ratio of the totals, and on how many maps and starts the policy "
        "was shorter.",
    )
    c.add_argument(
        "episodes", type=path_arg, metavar="DIR_OR_CSV", help="an evaluation folder or episodes CSV"
    )
    c.add_argument("--policies", required=True, help="comma-separated policies to compare")
    c.add_argument("--reference", default="greedy", help="the policy to compare with (default greedy)")
    c.add_argument(
        "--reference-from",
        type=path_arg,
        metavar="DIR_OR_CSV",
        help="read the reference's rows from this evaluation instead (run with the same --seed)",
    )
    c.add_argument("--per-map", action="store_true", help="also print every map's paired ratio")
    c.add_argument("--json", action="store_true", help="print JSON (every field, per map too)")
    c.set_defaults(func=_run_compare)
