"""Arguments of the robot commands (``next-goal``, ``replay``): the pose, and the explorer's policy and
settings."""

from __future__ import annotations

import argparse
import math
from typing import Any

from frontier4d.cli.run_args import add_policy_arguments, checkpoint_kwargs, option_kwargs
from frontier4d.policies.registry import import_policy_module, policy_options
from frontier4d.robot import Explorer, ExplorerConfig, robot_policies


def pose_arg(text: str) -> tuple[float, float, float]:
    """``type=`` of ``--pose X,Y,YAW``: three finite numbers (metres, metres, radians)."""
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(
            f"expected X,Y,YAW (three numbers: metres, metres, radians; --pose=-1,2,0 for a negative X), "
            f"got {text!r}"
        )
    return values  # type: ignore[return-value]


def add_explorer_args(p: argparse.ArgumentParser) -> None:
    """The options both commands pass to :class:`~frontier4d.robot.ExplorerConfig`."""
    p.add_argument("--policy", default="stour", help="policy name (default: stour)")
    add_policy_arguments(p, checkpoint_help="weights of a learned policy")
    p.add_argument("--robot-radius-m", type=float, default=0.15, help="robot radius (default 0.15)")
    p.add_argument("--laser-range-m", type=float, default=2.0, help="laser range the policy assumes (2.0)")
    p.add_argument("--laser-fov-deg", type=float, default=180.0, help="laser field of view (180)")
    p.add_argument(
        "--min-frontier-size-m",
        type=float,
        default=0.0,
        help="ignore frontier groups shorter than this (explore_lite's min_frontier_size; default 0: off)",
    )


def explorer_from_args(args: argparse.Namespace, **extra: Any):
    """The :class:`~frontier4d.robot.Explorer` of the command's options."""

    for module in args.policy_module:  # before the name is checked
        import_policy_module(module)
    name = args.policy
    if name not in robot_policies():
        Explorer(ExplorerConfig(policy=name))  # the explorer's own message: unknown, or not for robots
    policy_options(name)
    kwargs = option_kwargs([name], args.options, "--policy").get(name, {})
    if args.checkpoint is not None:
        kwargs.update(checkpoint_kwargs([name], [args.checkpoint], "--policy").get(name, {}))
    cfg = ExplorerConfig(
        policy=name,
        policy_kwargs=kwargs,
        robot_radius_m=args.robot_radius_m,
        laser_range_m=args.laser_range_m,
        laser_fov_deg=args.laser_fov_deg,
        min_frontier_size_m=args.min_frontier_size_m,
        **extra,
    )
    return Explorer(cfg)
