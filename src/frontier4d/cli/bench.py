"""``frontier4d bench NAME --json``: run one benchmark and print its figures as one JSON object.

Each benchmark is a module ``frontier4d.bench.<name>`` with ``run(quick: bool = False) -> dict``; every
object printed also says whether it was ``quick`` and on which ``machine`` it ran.
"""

from __future__ import annotations

import argparse
import importlib
import json

from frontier4d.bench.timing import machine_info

BENCHMARKS = {
    "sim": "primitive simulator steps per second vs. the vectorised-numpy reference",
    "state": "state construction (Dijkstra + contour + cloud) time vs. the scipy reference",
    "net": "Q-network forward / decision time and batched vs. batch-1 training throughput",
    "robot": "one goal of the robot explorer on a 100 x 100 m map at 0.05 m (stour, dgcnn, greedy)",
    "loop": "the robot explorer with the simulator robot in one process, no ROS: goals, refusals, explored",
}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run a benchmark and print machine-readable figures")
    p.add_argument("name", choices=sorted(BENCHMARKS), help="which benchmark")
    p.add_argument("--json", action="store_true", help="print one JSON object (the default output)")
    p.add_argument("--quick", action="store_true", help="fewer repetitions (for smoke checks)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    result = importlib.import_module(f"frontier4d.bench.{args.name}").run(quick=args.quick)
    result.setdefault("quick", bool(args.quick))
    result.setdefault("machine", machine_info())
    print(json.dumps(result, indent=None if args.json else 2))
    return 0
