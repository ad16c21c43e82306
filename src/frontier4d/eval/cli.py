"""``frontier4d evaluate`` (run the harness, then write the summary and figures) and
``frontier4d evaluate-report DIR`` (rewrite the summary and figures of an existing run)."""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import json
import sys
import time
import warnings
from pathlib import Path

from frontier4d.cli import path_arg
from frontier4d.config import EnvConfig, override
from frontier4d.errors import ConfigError, Frontier4DWarning

DEFAULT_TRIALS = 100
"""Start poses per map when neither --trials nor --starts is given (the paper's 100)."""


def run_trials(args: argparse.Namespace) -> int | None:
    """--trials, or its default when no --starts are given (None with --starts: one trial per pose)."""
    if args.starts is not None:
        return None
    return DEFAULT_TRIALS if args.trials is None else args.trials


def add_run_arguments(p: argparse.ArgumentParser, *, trials_help: str, seed_help: str) -> None:
    """The arguments every seeded run over maps shares (``evaluate``, ``oracle``): --maps, --trials,
    --seed, --workers, --out."""
    p.add_argument(
        "--maps",
        nargs="+",
        required=True,
        metavar="MAP",
        help="map files, folders, generated:SEED, or list files of HouseExpo ids",
    )
    which = p.add_mutually_exclusive_group()
    which.add_argument("--trials", type=int, default=None, help=f"{trials_help} (default {DEFAULT_TRIALS})")
    which.add_argument(
        "--starts",
        type=path_arg,
        default=None,
        metavar="FILE.csv",
        help="start poses to use instead of seeded draws: a CSV map,x_m,y_m,theta_rad (or an episodes.csv); "
        "trial t of a map starts from its t-th row",
    )
    p.add_argument("--seed", type=int, default=0, help=seed_help)
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--out", required=True, type=path_arg, metavar="DIR", help="result folder (resumed)")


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
        help="import a module or .py file that registers more policies (frontier4d.agents."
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
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.set_defaults(func=_run_evaluate)

    r = sub.add_parser("evaluate-report", help="rewrite summary.csv/.md and figures of an evaluation folder")
    r.add_argument("out", type=path_arg, metavar="DIR", help="an evaluation folder (holding episodes.csv)")
    r.add_argument("--no-figures", action="store_true", help="skip the figures")
    r.set_defaults(func=_run_report)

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


def _policy_params(name: str) -> dict[str, inspect.Parameter] | None:
    """Keyword parameters of the registered factory of policy ``name`` (None: unknown or unreadable)."""
    from frontier4d.agents import base

    base._load_builtin()
    factory = base._REGISTRY.get(name)
    if factory is None:
        return None
    try:
        return dict(inspect.signature(factory).parameters)
    except (TypeError, ValueError):
        return None


def _accepts_checkpoint(name: str) -> bool:
    """Whether the registered factory of policy ``name`` takes a ``checkpoint`` keyword."""
    params = _policy_params(name)
    return params is not None and "checkpoint" in params  # a factory swallowing **kwargs does not count


_NOT_OPTIONS = ("config", "checkpoint")
"""Factory parameters that ``--option`` does not set (``checkpoint`` has its own flag)."""


def option_kwargs(
    policies: list[str], values: list[str], policies_flag: str = "--policies"
) -> dict[str, dict]:
    """``--option POLICY.NAME=VALUE`` arguments as policy keyword arguments, checked against the policies'
    signatures (``config`` objects and ``checkpoint``, which has its own flag, are not options);
    ``policies_flag``: the flag that chose ``policies``, for the messages."""
    out: dict[str, dict] = {}
    for v in values:
        key, sep, raw = v.partition("=")
        policy, dot, name = key.strip().partition(".")
        if not (sep and dot and policy and name):
            raise ConfigError(f"--option {v!r}: expected POLICY.NAME=VALUE, e.g. tour.discount=0.5")
        if policy not in policies:
            raise ConfigError(f"--option {v}: policy {policy!r} is not {_chosen(policies, policies_flag)}")
        params = (_policy_params(policy) or {}).values()
        # a ``**kwargs`` factory takes any option; ``**_`` (greedy) discards them, so takes none
        takes_any = any(
            p.kind is inspect.Parameter.VAR_KEYWORD and not p.name.startswith("_") for p in params
        )
        named = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
        allowed = sorted(p.name for p in params if p.kind in named and p.name not in _NOT_OPTIONS)
        if name in _NOT_OPTIONS or not (takes_any or name in allowed):
            hint = f"its options: {', '.join(allowed)}" if allowed else "it takes no options"
            raise ConfigError(f"--option {v}: policy {policy!r} has no option {name!r} ({hint})")
        out.setdefault(policy, {})[name] = _option_value(raw)
    return out


def _chosen(policies: list[str], flag: str) -> str:
    """How a message names the chosen policies: ``among --policies a,b`` or ``--policy a``."""
    return f"among {flag} {','.join(policies)}" if flag == "--policies" else f"{flag} {','.join(policies)}"


def _option_value(raw: str):
    """An ``--option`` value: JSON (``0.5``, ``true``, ``[1, 2]``, ``"text"``), else a number as Python
    writes it (``.5``, ``+3``, ``05``), else the text itself."""
    try:
        return json.loads(raw)
    except ValueError:
        pass
    for cast in (int, float):
        try:
            return cast(raw)
        except ValueError:
            pass
    return raw


def checkpoint_kwargs(
    policies: list[str], values: list[str], policies_flag: str = "--policies"
) -> dict[str, dict]:
    """``--checkpoint`` values -> per-policy keyword arguments (``policies_flag``: as for
    :func:`option_kwargs`)."""
    from frontier4d.agents import available_policies

    out: dict[str, dict] = {}
    unknown = [p for p in policies if p not in available_policies()] if values else []
    if unknown:  # said as such, not as "takes no checkpoint"
        raise ConfigError(f"unknown policy {unknown[0]!r}; available: {', '.join(available_policies())}")
    for v in values:
        name, sep, path = v.partition("=")
        if sep and name in policies:
            if not _accepts_checkpoint(name):
                raise ConfigError(f"--checkpoint {v}: policy {name!r} takes no checkpoint")
            targets = [name]
        elif sep and name and "/" not in name and not Path(v).exists():
            raise ConfigError(f"--checkpoint {v}: policy {name!r} is not {_chosen(policies, policies_flag)}")
        else:
            path = v
            targets = [p for p in policies if _accepts_checkpoint(p)]
            if not targets:
                raise ConfigError(f"--checkpoint given but none of {','.join(policies)} takes a checkpoint")
            if len(targets) > 1:  # their weights differ in kind: one file cannot serve them all
                raise ConfigError(
                    f"--checkpoint {v}: {', '.join(targets)} each take a checkpoint; name the policy, e.g. "
                    f"--checkpoint {targets[0]}={v}"
                )
        if not path.strip():
            raise ConfigError(f"--checkpoint {v!r}: empty path")
        for t in targets:
            if "checkpoint" in out.get(t, {}):
                raise ConfigError(f"--checkpoint given twice for policy {t!r}")
            out.setdefault(t, {})["checkpoint"] = path
    return out


def _merge_kwargs(a: dict[str, dict], b: dict[str, dict]) -> dict[str, dict]:
    return {p: {**a.get(p, {}), **b.get(p, {})} for p in {**a, **b}}


def _run_evaluate(args: argparse.Namespace) -> int:
    from frontier4d.agents.base import import_policy_module
    from frontier4d.eval import evaluate
    from frontier4d.eval.harness import _policy_list

    modules = [import_policy_module(m) for m in args.policy_module]  # before the names are checked
    policies = _policy_list(args.policies)
    limits = {f: getattr(args, f) for f in ("max_decisions", "max_points") if getattr(args, f) is not None}
    for field, value in limits.items():
        if value < 1:
            raise ConfigError(f"--{field.replace('_', '-')} must be >= 1, got {value}")
    env_config = override(dataclasses.replace(EnvConfig(), **limits), args.env)
    if args.robots is not None:
        from frontier4d.team.evaluate import run_team_command

        return run_team_command(args, policies, env_config)
    t0 = time.perf_counter()
    out = evaluate(
        args.maps,
        policies,
        run_trials(args),
        args.seed,
        workers=args.workers,
        out_dir=args.out,
        env_config=env_config,
        policy_kwargs=_merge_kwargs(
            checkpoint_kwargs(policies, args.checkpoint), option_kwargs(policies, args.options)
        ),
        progress=not args.no_progress,
        trace_trials=args.trace_trials,
        ray_address=args.ray,
        policy_modules=modules,
        starts=args.starts,
    )
    _report(out, args.no_figures)
    print(f"evaluate: done in {time.perf_counter() - t0:.1f} s -> {out}", file=sys.stderr)
    return 0


def _report(out: Path, no_figures: bool) -> None:
    """Summary table on stdout, figures; then the episodes that raised: a warning naming the first, or
    an error (exit 1) when every episode did, since the table then only counts failures."""
    from frontier4d.eval import make_figures, summarize
    from frontier4d.eval.figures import recorded_goal
    from frontier4d.eval.records import EPISODES_CSV, EvaluationError, read_episodes
    from frontier4d.eval.summary import summary_markdown

    if not no_figures:
        recorded_goal(out)  # an unreadable run.json fails before summary.csv is rewritten
    summary = summarize(out)
    print(summary_markdown(summary), end="")
    if not no_figures:
        for f in make_figures(out):
            print(f"figure: {f}", file=sys.stderr)
    n_error, n = sum(r.n_error for r in summary), sum(r.n for r in summary)
    if n_error:  # the summary counts them; the rows name the first
        e = next(r for r in read_episodes(out / EPISODES_CSV) if r["error"])
        what = (
            f"{n_error} of {n} episodes ended in an error, e.g. {e['map']} / {e['policy']} / "
            f"trial {e['trial']}: {e['error']} (the error column of {out / EPISODES_CSV})"
        )
        if n_error == n:
            raise EvaluationError(what)
        warnings.warn(what, Frontier4DWarning, stacklevel=2)


def _run_report(args: argparse.Namespace) -> int:
    _report(args.out, args.no_figures)
    return 0


def _run_compare(args: argparse.Namespace) -> int:
    from frontier4d.eval.compare import (
        comparison_json,
        comparison_markdown,
        paired_comparison,
        per_map_markdown,
        read_rows,
    )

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
