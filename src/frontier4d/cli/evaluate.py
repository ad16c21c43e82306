"""``frontier4d evaluate``: run the harness, then write the summary and figures."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

from frontier4d.cli.evaluate_report import report
from frontier4d.cli.run_args import (
    add_comm_range_argument,
    add_run_arguments,
    checkpoint_kwargs,
    merge_kwargs,
    option_kwargs,
    run_trials,
)
from frontier4d.config import EnvConfig
from frontier4d.errors import ConfigError
from frontier4d.evaluation import evaluate
from frontier4d.evaluation.jobs import policy_names
from frontier4d.overrides import override
from frontier4d.policies.registry import import_policy_module
from frontier4d.team.evaluate import run_team_command


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate",
        help="evaluate policies on maps from the same seeded starts (paper Sec. V-B)",
        description="Run every policy --trials times on every map from the same seeded start poses; write "
        "DIR/episodes.csv (streamed, resumable), DIR/summary.csv, DIR/summary.md and DIR/figures/.",
    )
    add_run_arguments(
        p,
        trials_help="start poses per map (paper: 100)",
        seed_help="run seed: fixes the start poses and noise",
    )
    p.add_argument(
        "--policies",
        default="greedy,cost,random",
        help="comma-separated policy names (default: greedy,cost,random)",
    )
    p.add_argument(
        "--checkpoint",
        action="append",
        default=[],
        metavar="[POLICY=]PATH",
        help="checkpoint of the learned policy (PATH alone when one selected policy takes a "
        "checkpoint), or of one policy with POLICY=PATH; repeatable, once per policy",
    )
    p.add_argument(
        "--policy-module",
        action="append",
        default=[],
        metavar="MODULE|FILE.py",
        help="import a module or .py file that registers more policies (frontier4d.policies."
        "register_policy), in this process and every worker; repeatable",
    )
    p.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="POLICY.NAME=VALUE",
        help="a keyword argument for one policy (JSON value, else a string), e.g. "
        "--option tour.discount=0.5; repeatable; recorded in DIR/run.json",
        dest="options",
    )
    p.add_argument(
        "--max-decisions",
        type=int,
        default=None,
        metavar="N",
        help=f"end an episode (a failure) after N decisions (default {EnvConfig().max_decisions})",
    )
    p.add_argument(
        "--max-points",
        type=int,
        default=None,
        metavar="N",
        help=f"N_max, points in the padded observation (default {EnvConfig().max_points}); large "
        "buildings need more",
    )
    p.add_argument(
        "--env",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="an environment setting (frontier4d.config.EnvConfig, dotted into sim / state / nav / "
        "reward), e.g. --env sim.laser_range_m=4 --env sim.laser_fov_deg=360; repeatable; recorded in "
        "DIR/run.json, so a resumed run must give the same",
    )
    p.add_argument(
        "--trace-trials",
        type=int,
        default=None,
        metavar="N",
        help="keep trajectories/curves only for trials below N (default: all)",
    )
    p.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help="run the episodes on --workers Ray actors (the optional extra frontier4d[ray]): `local` "
        "starts Ray on this machine; `auto`, HOST:PORT or ray://HOST:PORT join a running cluster",
    )
    p.add_argument(
        "--robots",
        default=None,
        metavar="K[,K...]",
        help="evaluate teams of K robots instead (frontier4d.team: episodes.csv with makespan_m, "
        "team_summary.md; docs/team.md)",
    )
    add_comm_range_argument(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.set_defaults(func=_run_evaluate)


def _run_evaluate(args: argparse.Namespace) -> int:

    modules = [import_policy_module(m) for m in args.policy_module]  # before the names are checked
    policies = policy_names(args.policies)
    limits = {f: getattr(args, f) for f in ("max_decisions", "max_points") if getattr(args, f) is not None}
    for field, value in limits.items():
        if value < 1:
            raise ConfigError(f"--{field.replace('_', '-')} must be >= 1, got {value}")
    env_config = override(dataclasses.replace(EnvConfig(), **limits), args.env)
    if args.robots is not None:
        return run_team_command(args, policies, env_config)
    if args.comm_range_m is not None:
        raise ConfigError("--comm-range-m needs --robots (a team)")
    t0 = time.perf_counter()
    out = evaluate(
        args.maps,
        policies,
        run_trials(args),
        args.seed,
        workers=args.workers,
        out_dir=args.out,
        env_config=env_config,
        policy_kwargs=merge_kwargs(
            checkpoint_kwargs(policies, args.checkpoint), option_kwargs(policies, args.options)
        ),
        progress=not args.no_progress,
        trace_trials=args.trace_trials,
        ray_address=args.ray,
        policy_modules=modules,
        starts=args.starts,
    )
    report(out, args.no_figures)
    print(f"evaluate: done in {time.perf_counter() - t0:.1f} s -> {out}", file=sys.stderr)
    return 0
