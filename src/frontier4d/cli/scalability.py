"""``frontier4d scalability``: decision time and memory against map size."""

from __future__ import annotations

import argparse
import sys

from frontier4d.cli import path_arg
from frontier4d.cli.run_args import checkpoint_kwargs
from frontier4d.config import MAX_TRIALS
from frontier4d.evaluation.scalability import (
    DEFAULT_SIZES,
    MIN_SIZE,
    SCALABILITY_CSV,
    SCALABILITY_PNG,
    scalability_study,
)


def register(sub: argparse._SubParsersAction) -> None:

    p = sub.add_parser(
        "scalability",
        help="decision time and memory against map size on generated floor plans",
        description="Run a few seeded episodes of one policy on generated S x S floor plans and measure, for "
        "their first decisions, the state build + policy act time (ms, median) and peak memory "
        "(tracemalloc for numpy, peak-RSS growth). Writes DIR/scalability.csv and DIR/scalability.png; a "
        "rerun into DIR skips the sizes already measured and refuses other settings (DIR/scalability.json).",
    )
    p.add_argument(
        "--sizes",
        default=DEFAULT_SIZES,
        help=f"comma-separated map sizes in cells per side, each >= {MIN_SIZE} (default {DEFAULT_SIZES})",
    )
    p.add_argument("--policy", default="greedy", help="policy name (greedy, dgcnn, ...)")
    p.add_argument("--out", required=True, type=path_arg, metavar="DIR", help="result folder (appended)")
    p.add_argument(
        "--episodes", type=int, default=2, help=f"episodes per size, at most {MAX_TRIALS:,} (default 2)"
    )
    p.add_argument("--decisions", type=int, default=5, help="decisions measured per episode (default 5)")
    p.add_argument("--seed", type=int, default=0, help="map and episode seed (default 0)")
    p.add_argument("--checkpoint", default=None, metavar="PATH", help="checkpoint of a learned policy")
    p.set_defaults(func=_run_cli)


def _run_cli(args: argparse.Namespace) -> int:

    kwargs = None
    if args.checkpoint is not None:  # a policy that takes none, or an empty path, is refused
        kwargs = checkpoint_kwargs([args.policy], [args.checkpoint]).get(args.policy)
    out = scalability_study(
        args.sizes,
        args.policy,
        args.out,
        episodes=args.episodes,
        decisions=args.decisions,
        seed=args.seed,
        policy_kwargs=kwargs,
        progress=True,
    )
    print(f"scalability: -> {out / SCALABILITY_CSV}, {out / SCALABILITY_PNG}", file=sys.stderr)
    return 0
