"""``frontier4d next-goal``: one exploration goal on a ROS map file saved mid-exploration."""

from __future__ import annotations

import argparse
import json
import math

from frontier4d.cli import path_arg
from frontier4d.cli.robot_args import add_explorer_args, explorer_from_args, pose_arg
from frontier4d.robot.mapfile import read_map_yaml


def register(sub: argparse._SubParsersAction) -> None:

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


def _next_goal(args: argparse.Namespace) -> int:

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
