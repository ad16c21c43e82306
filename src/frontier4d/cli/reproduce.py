"""``frontier4d reproduce``: regenerate every results table and figure (resumable; ``--quick`` for a
check)."""

from __future__ import annotations

import argparse
import sys

from frontier4d.cli import path_arg
from frontier4d.evaluation.reproduce import STEPS, MapSets, reproduce


def register(sub: argparse._SubParsersAction) -> None:

    p = sub.add_parser(
        "reproduce",
        help="regenerate every results table and figure (resumable; --quick for a check)",
        description="Run, in order: the paper-protocol comparison on the four HouseExpo test maps, the 37 "
        "HouseExpo test-split maps, the larger scalability maps, the DungeonMaps test maps, the oracle bound "
        "for the same starts, and "
        "the decision-time scalability study; each into its own sub-folder of --out, each resumable.",
    )
    p.add_argument("--out", required=True, type=path_arg, metavar="DIR", help="results folder (docs/results)")
    p.add_argument("--quick", action="store_true", help="few trials and small sizes (a check, not results)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help="run the evaluation steps on --workers Ray actors (frontier4d[ray]; see evaluate --ray)",
    )
    p.add_argument(
        "--maps-override",
        nargs="+",
        default=None,
        metavar="MAP",
        help="use these maps for every evaluation step instead of the data folder's",
    )
    p.add_argument("--policies", default=None, help="comma-separated policies (default: every available one)")
    p.add_argument(
        "--steps",
        default=None,
        help=f"comma-separated steps to run, with their oracles (default: all; {', '.join(STEPS)})",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress output")
    p.set_defaults(func=_run_cli)


def _run_cli(args: argparse.Namespace) -> int:
    sets = None
    if args.maps_override:
        m = tuple(args.maps_override)
        sets = MapSets(houseexpo4=m, test37=m, scalability=m, kth=m, dungeon=m, real=m)
    # "" or "," is no policy (an error), not "every available one" (the default when --policies is absent)
    pols = [p.strip() for p in args.policies.split(",")] if args.policies is not None else None
    rep = reproduce(
        args.out,
        quick=args.quick,
        map_sets=sets,
        policies=pols,
        workers=args.workers,
        progress=not args.no_progress,
        ray_address=args.ray,
        steps=[s.strip() for s in args.steps.split(",")] if args.steps is not None else None,
    )
    print(f"reproduce: {len(rep.steps)} steps done -> {args.out} (see reproduce.json)", file=sys.stderr)
    return 0
