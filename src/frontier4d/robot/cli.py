"""``frontier4d next-goal`` (one goal on a ROS map file) and ``frontier4d replay`` (a recorded ROS bag)."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any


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
    p.add_argument("--checkpoint", default=None, metavar="PATH", help="weights of a learned policy")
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
    from frontier4d.agents.base import import_policy_module, policy_options
    from frontier4d.eval.cli import checkpoint_kwargs, option_kwargs
    from frontier4d.robot import Explorer, ExplorerConfig, robot_policies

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


def register(sub: argparse._SubParsersAction) -> None:
    from frontier4d.cli import path_arg

    p = sub.add_parser(
        "next-goal",
        help="the next exploration goal on a ROS map_server map saved mid-exploration",
        description="Read a map_server YAML + image (unknown = 205), choose the next exploration goal from "
        "the robot's pose and print it in the map's own frame (metres, the YAML's origin).",
    )
    p.add_argument("map", type=path_arg, metavar="MAP.yaml", help="map_server YAML file")
    p.add_argument(
        "--pose",
        required=True,
        type=pose_arg,
        metavar="X,Y,YAW",
        help="robot pose in the map frame (m, m, rad)",
    )
    add_explorer_args(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_next_goal)
    from frontier4d.robot.replay import register_replay

    register_replay(sub)


def _next_goal(args: argparse.Namespace) -> int:
    from frontier4d.robot.mapfile import read_map_yaml

    explorer = explorer_from_args(args)
    grid, res, origin = read_map_yaml(args.map)
    result = explorer.update(grid, res, origin, args.pose)
    d = result.to_dict()
    if args.json:
        print(json.dumps(d))
        return 0
    if result.goal is not None:
        x, y, yaw = result.goal
        length = sum(math.dist(a, b) for a, b in zip(d["path"][:-1], d["path"][1:], strict=True))
        n = len(d["path"])
        print(f"goal: x={x:.3f} y={y:.3f} yaw={yaw:.3f} ({result.reason}; path {length:.2f} m, {n} points)")
    if result.done:
        print(f"done: {result.reason}")
    print(
        f"explored {result.explored_area_m2:.1f} m^2, {result.n_frontier_cells} reachable frontier cells, "
        f"{result.compute_ms:.0f} ms ({result.policy})"
    )
    return 0
