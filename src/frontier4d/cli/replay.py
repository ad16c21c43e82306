"""``frontier4d replay BAG --out DIR``: the explorer on every map update of a recorded ROS bag
(:func:`frontier4d.robot.replay.replay_bag`)."""

from __future__ import annotations

import argparse

from frontier4d.cli import path_arg
from frontier4d.cli.robot_args import add_explorer_args, explorer_from_args
from frontier4d.errors import MapError
from frontier4d.evaluation.records import output_folder
from frontier4d.robot.replay import replay_bag


def register(sub: argparse._SubParsersAction) -> None:

    p = sub.add_parser(
        "replay",
        help="run the explorer on every map update of a recorded ROS 1 / ROS 2 bag",
        description="Read a ROS 1 (.bag) or ROS 2 (folder) bag with rosbags, run the explorer on every "
        "map message with the latest pose before it, and write goals.csv and a picture per update "
        "(or one GIF) into --out.",
    )
    p.add_argument("bag", type=path_arg, metavar="BAG", help="a ROS 1 .bag file or a ROS 2 bag folder")
    p.add_argument("--out", required=True, type=path_arg, metavar="DIR", help="output folder")
    p.add_argument("--map-topic", default="/map", help="nav_msgs/OccupancyGrid topic (default /map)")
    p.add_argument(
        "--pose-topic",
        default=None,
        help="PoseStamped / PoseWithCovarianceStamped / Odometry topic of the robot's pose in the map "
        "frame (default: /tf, --global-frame -> --robot-frame)",
    )
    p.add_argument("--global-frame", default="map", help="map frame for /tf (default map)")
    p.add_argument("--robot-frame", default="base_link", help="robot frame for /tf (default base_link)")
    p.add_argument("--gif", action="store_true", help="one replay.gif instead of a PNG per update")
    p.add_argument("--no-pictures", action="store_true", help="goals.csv only")
    p.add_argument("--return-to-init", action="store_true", help="when done, drive back to the first pose")
    add_explorer_args(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:

    explorer = explorer_from_args(args, return_to_init=bool(args.return_to_init))
    if not args.bag.exists():
        raise MapError(f"{args.bag}: bag not found")
    out = output_folder(args.out, "replay output folder")
    s = replay_bag(
        args.bag,
        out,
        explorer,
        map_topic=args.map_topic,
        pose_topic=args.pose_topic,
        global_frame=args.global_frame,
        robot_frame=args.robot_frame,
        gif=args.gif,
        pictures=not args.no_pictures,
    )
    extra = f", {s.skipped} maps before the first pose skipped" if s.skipped else ""
    refused = f", {s.errors} refused (reason 'error')" if s.errors else ""
    print(f"replayed {s.updates} map updates{extra}{refused} -> {s.csv_path}")
    if s.pictures:
        print(f"pictures: {s.pictures[0].parent if not args.gif else s.pictures[0]}")
    return 0
