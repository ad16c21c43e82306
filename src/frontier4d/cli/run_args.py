"""Arguments the run commands share (``evaluate``, ``oracle``, ``demo``, ``scalability``): maps, trials or
starts, seed, workers and output folder; ``--checkpoint`` and ``--option`` into per-policy keyword
arguments."""

from __future__ import annotations

import argparse
import inspect
from pathlib import Path

from frontier4d.cli import path_arg
from frontier4d.errors import ConfigError
from frontier4d.overrides import option_value
from frontier4d.policies import available_policies
from frontier4d.policies.registry import policy_factory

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


def add_policy_arguments(p: argparse.ArgumentParser, *, checkpoint_help: str) -> None:
    """``--checkpoint``, ``--option POLICY.NAME=VALUE`` and ``--policy-module``: the options of a command
    that runs one policy (demo, next-goal, replay), read as ``evaluate`` reads its own."""
    p.add_argument("--checkpoint", default=None, metavar="PATH", help=checkpoint_help)
    p.add_argument(
        "--option",
        action="append",
        default=[],
        dest="options",
        metavar="POLICY.NAME=VALUE",
        help="a keyword argument for the policy, as in `frontier4d evaluate`; repeatable",
    )
    p.add_argument(
        "--policy-module",
        action="append",
        default=[],
        metavar="MODULE|FILE.py",
        help="import a module or .py file that registers more policies first; repeatable",
    )


def add_comm_range_argument(p: argparse.ArgumentParser) -> None:
    """``--comm-range-m METRES`` of the team commands (``demo`` and ``evaluate`` with ``--robots``)."""
    p.add_argument(
        "--comm-range-m",
        type=float,
        default=None,
        metavar="METRES",
        help="with --robots: every robot keeps its own map, and maps merge between robots closer than "
        "this (default: one shared map)",
    )


def _policy_params(name: str) -> dict[str, inspect.Parameter] | None:
    """Keyword parameters of the registered factory of policy ``name`` (None: unknown or unreadable)."""
    factory = policy_factory(name)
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
        out.setdefault(policy, {})[name] = option_value(raw)
    return out


def _chosen(policies: list[str], flag: str) -> str:
    """How a message names the chosen policies: ``among --policies a,b`` or ``--policy a``."""
    return f"among {flag} {','.join(policies)}" if flag == "--policies" else f"{flag} {','.join(policies)}"


def checkpoint_kwargs(
    policies: list[str], values: list[str], policies_flag: str = "--policies"
) -> dict[str, dict]:
    """``--checkpoint`` values -> per-policy keyword arguments (``policies_flag``: as for
    :func:`option_kwargs`)."""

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


def merge_kwargs(a: dict[str, dict], b: dict[str, dict]) -> dict[str, dict]:
    return {p: {**a.get(p, {}), **b.get(p, {})} for p in {**a, **b}}
