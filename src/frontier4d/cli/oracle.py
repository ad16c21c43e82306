"""``frontier4d oracle``: the full-knowledge oracle tour for every evaluation start."""

from __future__ import annotations

import argparse
import json
import sys

from frontier4d.cli import path_arg
from frontier4d.cli.run_args import add_run_arguments, run_trials
from frontier4d.config import EnvConfig, to_dict
from frontier4d.errors import ConfigError
from frontier4d.evaluation.oracle import (
    ORACLE_CSV,
    check_matches_eval,
    ratio_markdown,
    ratio_table,
    read_oracle,
    run_oracle,
)
from frontier4d.evaluation.records import (
    EPISODES_CSV,
    EvaluationError,
    existing_folder,
    read_episodes,
)
from frontier4d.evaluation.starts import normalise_starts, starts_record
from frontier4d.overrides import override
from frontier4d.planning.coverage import DEFAULT_SPACING_M

# ------------------------------------------------------------------------------------------------ CLI


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "oracle",
        help="full-knowledge oracle tour for every evaluation start (near-lower bound on the path)",
        description="Plan, for every (map, trial) start that `frontier4d evaluate --seed S` uses, a short "
        "tour from which the laser sees the target coverage of the free space, knowing the map in advance "
        "(greedy / cost-aware set cover + 2-opt). Writes DIR/oracle.csv (streamed, resumable).",
    )

    add_run_arguments(
        p,
        trials_help="start poses per map (as in evaluate)",
        seed_help="run seed (the same as evaluate's gives its starts)",
    )
    p.add_argument("--coverage", type=float, default=0.95, help="target explored ratio (default 0.95)")
    p.add_argument(
        "--spacing",
        type=float,
        default=DEFAULT_SPACING_M,
        metavar="M",
        help=f"viewpoint lattice spacing in metres (default {DEFAULT_SPACING_M})",
    )
    p.add_argument(
        "--env",
        action="append",
        default=[],
        metavar="sim.FIELD=VALUE",
        help="a simulator setting, as evaluate's --env sim.* (e.g. sim.laser_range_m=4): give the "
        "evaluation's own so that the tours see with the same laser; repeatable",
    )
    p.add_argument(
        "--eval",
        type=path_arg,
        default=None,
        metavar="EVAL_DIR",
        help="also write the path/oracle ratio table against this evaluation folder",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run_cli)


def _run_cli(args: argparse.Namespace) -> int:

    other = [e for e in args.env if not e.strip().startswith("sim.")]
    if other:
        raise ConfigError(
            f"--env {other[0]}: the oracle takes only simulator settings (sim.FIELD=VALUE); --coverage sets "
            "its goal"
        )
    sim_config = override(EnvConfig(), args.env).sim
    if args.eval is not None:  # a bad --eval fails now, not after the tours are planned
        eval_dir = existing_folder(args.eval, "an evaluation folder holding episodes.csv")
        if not (eval_dir / EPISODES_CSV).is_file():
            raise EvaluationError(f"--eval {eval_dir}: no {EPISODES_CSV} (run `frontier4d evaluate` first)")
        if not read_episodes(eval_dir / EPISODES_CSV):
            raise EvaluationError(f"--eval {eval_dir / EPISODES_CSV}: no episodes recorded")
        planned = {
            "sim_config": json.loads(json.dumps(to_dict(sim_config))),
            "coverage": float(args.coverage),
            "starts": starts_record(None if args.starts is None else normalise_starts(args.starts)),
        }
        check_matches_eval(eval_dir, planned, args.out)
    out = run_oracle(
        args.maps,
        run_trials(args),
        args.seed,
        workers=args.workers,
        out_dir=args.out,
        coverage=args.coverage,
        spacing_m=args.spacing,
        sim_config=sim_config,
        progress=not args.no_progress,
        starts=args.starts,
    )
    rows = read_oracle(out / ORACLE_CSV)
    ok = [r for r in rows if r["success"] == "1"]
    print(f"oracle: {len(ok)}/{len(rows)} tours reached the target -> {out / ORACLE_CSV}", file=sys.stderr)
    if args.eval is not None:
        print(ratio_markdown(ratio_table(args.eval, out)), end="")
    return 0
