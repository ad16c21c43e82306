"""``frontier4d oracle-ratio``: path length / oracle tour length per map and policy."""

from __future__ import annotations

import argparse

from frontier4d.cli import path_arg
from frontier4d.evaluation.oracle import (
    ratio_markdown,
    ratio_table,
)


def _run_ratio_cli(args: argparse.Namespace) -> int:
    print(ratio_markdown(ratio_table(args.eval_dir, args.oracle_dir, figure=not args.no_figures)), end="")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    r = sub.add_parser(
        "oracle-ratio",
        help="path length / oracle tour length per map and policy",
        description="Join EVAL_DIR/episodes.csv with ORACLE_DIR/oracle.csv by (map, trial) "
        "and write ORACLE_DIR/oracle_ratio.csv, .md and figures/oracle_ratio.png.",
    )
    r.add_argument("eval_dir", type=path_arg, metavar="EVAL_DIR")
    r.add_argument("oracle_dir", type=path_arg, metavar="ORACLE_DIR")
    r.add_argument("--no-figures", action="store_true", help="skip the figure")
    r.set_defaults(func=_run_ratio_cli)
