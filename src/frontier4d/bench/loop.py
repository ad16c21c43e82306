"""``frontier4d bench loop``: the robot explorer (:class:`frontier4d.robot.Explorer`) closing the loop with
the simulator robot in one process, without ROS.

:class:`frontier4d.robot.ros.sim_robot.SimRobot` plays the robot and its navigation stack: its belief is
published as a 0.05 m OccupancyGrid with the origin at (-8, -8) m, and it drives to each goal with the
library's path follower and reports a goal it cannot reach (:func:`~frontier4d.robot.ros.sim_robot.
explore_in_process`). The explorer sees only that map and the pose, with ``return_to_init`` on. Each case
(a map, a policy, the explorer's frontier rules, a start seed) reports the goals sent, how many the robot
refused and why, the ground-truth explored share of the simulator's reachable free cells, the path driven
and the done reason.

Cases: ``generated:3`` (a 16 m building) for stour, dgcnn and greedy from seeds 0 and 1, and for stour
and dgcnn the same with the tours' exact stop-to-stop distances (``tour_distances: "exact"``; the
explorer's default is ``"coarse"``, ``ExplorerConfig.coarse_tour_distances``); with the shared data, the
two real-robot maps of ``real_slam/`` (the ``wrs20-arena`` and the cluttered ``brsu-c069`` lab) for
greedy and stour, with the paper's frontier set (``state: "paper"``) and with ``EnvConfig.real_map()``'s
frontier rules (``state: "real_map"``). ``--quick``: stour on ``generated:3`` from seed 0 only.
"""

from __future__ import annotations

import os
import time
from collections import Counter

import torch

from frontier4d.bench.timing import machine_info
from frontier4d.config import EnvConfig
from frontier4d.maps import data_dir
from frontier4d.robot import Explorer, ExplorerConfig
from frontier4d.robot.ros.sim_robot import SimRobot, explore_in_process

OFFSET_XY = (-8.0, -8.0)
MAX_GOALS = 300
REAL_MAPS = ("real_slam/wrs20-arena/map.yaml", "real_slam/brsu-c069/map.yaml")


def cases(quick: bool = False) -> list[tuple[str, str, str, int, str]]:
    """``(map spec, policy, state, seed, tour distances)`` of every case (module docstring)."""
    if quick:
        return [("generated:3", "stour", "paper", 0, "coarse")]
    out = [("generated:3", p, "paper", s, "coarse") for p in ("stour", "dgcnn", "greedy") for s in (0, 1)]
    out += [("generated:3", p, "paper", s, "exact") for p in ("stour", "dgcnn") for s in (0, 1)]
    root = data_dir()
    if root is not None:
        for rel in REAL_MAPS:
            if (root / rel).is_file():
                for state in ("paper", "real_map"):
                    out.extend((str(root / rel), p, state, 0, "coarse") for p in ("greedy", "stour"))
    return out


def run_case(map_spec: str, policy: str, state: str, seed: int, tour_distances: str = "coarse") -> dict:
    """One closed loop (module docstring) and its figures."""
    robot = SimRobot(map_spec, seed=seed, offset_xy=OFFSET_XY)
    kwargs = {"state": EnvConfig.real_map().state} if state == "real_map" else {}
    kwargs["coarse_tour_distances"] = tour_distances == "coarse"
    explorer = Explorer(ExplorerConfig(policy=policy, return_to_init=True, **kwargs))
    c0, t0 = time.process_time(), time.perf_counter()
    results, failures = explore_in_process(robot, explorer, MAX_GOALS)
    stats = robot.stats()
    last = results[-1]
    return {
        "map": map_spec if map_spec.startswith("generated:") else os.path.relpath(map_spec, data_dir()),
        "policy": policy,
        "state": state,
        "seed": seed,
        "tour_distances": tour_distances,
        "goals": stats["goals_received"],
        "refused": len(failures),
        "refused_reasons": dict(sorted(Counter(why for _, why in failures).items())),
        "explored": round(stats["explored_ratio"], 4),
        "path_m": round(stats["path_length_m"], 1),
        "done": bool(last.done),
        "reason": last.reason,
        "goals_in_obstacle": stats["goals_in_obstacle"],
        "goals_in_unknown": stats["goals_in_unknown"],
        "s": round(time.perf_counter() - t0, 1),
        "cpu_s": round(time.process_time() - c0, 1),
    }


def run(quick: bool = False) -> dict:
    torch.set_num_threads(1)
    return {
        "benchmark": "loop",
        "offset_xy": list(OFFSET_XY),
        "max_goals": MAX_GOALS,
        "explored": "ground-truth share of the simulator's reachable free cells (the paper's definition)",
        "cases": [run_case(*c) for c in cases(quick)],
        "load_average": [round(v, 2) for v in os.getloadavg()],
        "machine": machine_info(),
    }
