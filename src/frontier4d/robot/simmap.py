"""The simulator as a robot's SLAM would show it: its belief map as an OccupancyGrid at a robot's
resolution, in a map frame, with the robot's pose.

The map frame is the simulator's unpadded map frame (:meth:`frontier4d.sim.Simulator.sim_to_map`) shifted
by ``offset_xy`` (so tests can use a SLAM-like origin such as ``(-8, -8)``). The grid covers the padded
simulator grid; each cell takes the belief of the simulator cell under its centre (``FREE`` -> 0,
``OCCUPIED`` -> 100, ``UNKNOWN`` -> -1). What the tests, the bag replays and the ROS closed loop feed the
explorer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from frontier4d.env import ExploreEnv
from frontier4d.grid import FREE, OCCUPIED
from frontier4d.policies import make_policy

ROS_RESOLUTION_M = 0.05
"""The resolution gmapping, slam_toolbox and cartographer write by default."""


@dataclass(frozen=True)
class RobotMap:
    """One OccupancyGrid snapshot: ``grid`` ``int8 [H, W]``, ``resolution_m``, ``origin`` ``(x, y, yaw)``
    and the robot's ``pose`` ``(x, y, yaw)``, all in the map frame."""

    grid: np.ndarray
    resolution_m: float
    origin: tuple[float, float, float]
    pose: tuple[float, float, float]


def belief_to_occupancy(belief: np.ndarray, src_res_m: float, dst_res_m: float) -> np.ndarray:
    """``int8`` OccupancyGrid at ``dst_res_m`` of a belief grid at ``src_res_m`` (same corner, cells
    sampled at their centres; ``ceil`` of the extent, the last row / column clipped to the grid)."""
    h, w = belief.shape
    scale = src_res_m / dst_res_m
    oh, ow = max(1, math.ceil(h * scale - 1e-9)), max(1, math.ceil(w * scale - 1e-9))
    rows = np.minimum(((np.arange(oh) + 0.5) / scale).astype(np.int64), h - 1)
    cols = np.minimum(((np.arange(ow) + 0.5) / scale).astype(np.int64), w - 1)
    b = belief[np.ix_(rows, cols)]
    out = np.full(b.shape, -1, dtype=np.int8)
    out[b == FREE] = 0
    out[b == OCCUPIED] = 100
    return out


def simulator_map(
    sim: Any, resolution_m: float = ROS_RESOLUTION_M, offset_xy: tuple[float, float] = (0.0, 0.0)
) -> RobotMap:
    """The :class:`RobotMap` of a :class:`~frontier4d.sim.Simulator`'s current belief and pose."""
    grid = belief_to_occupancy(sim.belief, sim.resolution_m, resolution_m)
    ox, oy = sim.sim_to_map(0.0, 0.0)
    x, y, th = sim.sim_to_map_pose(sim.pose)
    dx, dy = (float(v) for v in offset_xy)
    return RobotMap(grid, float(resolution_m), (ox + dx, oy + dy, 0.0), (x + dx, y + dy, float(th)))


def explore_snapshots(
    map_spec: Any,
    decisions: int,
    *,
    seed: int = 0,
    policy: str = "greedy",
    resolution_m: float = ROS_RESOLUTION_M,
    offset_xy: tuple[float, float] = (0.0, 0.0),
    config: Any = None,
) -> list[RobotMap]:
    """Run ``decisions`` decisions of ``policy`` on an :class:`~frontier4d.env.ExploreEnv` of one map and
    return the :class:`RobotMap` after the start scan and after every decision (fewer when the episode
    ends first): maps saved mid-exploration, with the robot where it was."""
    env = ExploreEnv([map_spec], config=config)
    obs, _ = env.reset(seed=seed)
    pol = make_policy(policy)
    pol.reset(env, seed)
    out = [simulator_map(env.sim, resolution_m, offset_xy)]
    for _ in range(decisions):
        obs, _, terminated, truncated, _ = env.step(pol.act(obs))
        out.append(simulator_map(env.sim, resolution_m, offset_xy))
        if terminated or truncated:
            break
    return out
