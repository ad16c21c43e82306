"""Team start poses: robots deployed from one base (issue 29, build item 2).

Robot 0 starts at the base pose (in an evaluation: the seeded single-robot start of
:mod:`frontier4d.evaluation.seeding`, so a team and one robot start from the same place); robots 1, 2, ...
are placed around it, each within ``radius_m`` (1.5 m) of the base, its disc clear of walls, at least
two radii plus ``gap_m`` from every robot placed before it, and in the base's free component. Candidates
are drawn one after another (uniform in the disc around the base, heading uniform) from one generator,
``SeedSequence([seed, crc32(map), trial, 3])`` in an evaluation (:func:`team_start_rng`; the single-robot
trial draws use the streams 0, 1 and 2), and robot ``i`` takes the ``i``-th accepted candidate: the draws
never depend on the team size, so the first ``K - 1`` robots of a team of ``K`` stand where the team of
``K - 1`` stands, and every method sees the same starts.
"""

from __future__ import annotations

import math

import numpy as np

from frontier4d.config import SimConfig
from frontier4d.errors import ConfigError, PoseError
from frontier4d.evaluation.seeding import map_hash
from frontier4d.grid import world_to_grid
from frontier4d.maps import OccupancyMap
from frontier4d.sim import Simulator, label_components
from frontier4d.team.sim import MAX_ROBOTS

TEAM_START_STREAM = 3
"""The fourth stream of a trial's ``SeedSequence`` (after start pose, env and policy seeds)."""

MAX_CANDIDATES = 20_000
"""Candidate draws before a placement gives up (a base with no room for the team around it)."""


def team_start_rng(seed: int, map_name: str, trial: int) -> np.random.Generator:
    """The generator of trial ``trial``'s teammate placements on ``map_name`` under run seed ``seed``."""
    return np.random.default_rng(
        np.random.SeedSequence([int(seed), map_hash(map_name), int(trial), TEAM_START_STREAM])
    )


def team_start_poses(
    occ_map: OccupancyMap,
    sim_config: SimConfig,
    base_pose: tuple[float, float, float],
    n_robots: int,
    rng: np.random.Generator,
    radius_m: float = 1.5,
    gap_m: float = 0.1,
) -> list[tuple[float, float, float]]:
    """``n_robots`` start poses ``(x_m, y_m, theta_rad)`` in the map's frame: ``base_pose`` first, then the
    teammates around it (module docstring).

    Raises:
        PoseError: the base pose is refused by the simulator, or no room for the team was found within
            ``radius_m`` after :data:`MAX_CANDIDATES` draws.
    """
    if isinstance(n_robots, bool) or not isinstance(n_robots, int) or not 1 <= n_robots <= MAX_ROBOTS:
        raise ConfigError(f"a team has 1 to {MAX_ROBOTS} robots, got {n_robots!r}")
    if not (math.isfinite(radius_m) and radius_m > 0) or not (math.isfinite(gap_m) and gap_m >= 0):
        raise ConfigError(f"radius_m must be > 0 and gap_m >= 0, got {radius_m!r}, {gap_m!r}")
    sim = Simulator(occ_map, SimConfig(**{**sim_config.__dict__, "start_rotation_scan": False}), rng)
    bx, by = sim.check_start_pose(base_pose)[:2]  # padded simulator frame
    labels, _ = label_components(sim.cspace_free)
    res = sim.resolution_m
    base_label = labels[world_to_grid(bx, by, res)]
    min_gap = 2.0 * sim_config.robot_radius_m + gap_m
    placed = [(bx, by)]
    poses = [tuple(float(v) for v in base_pose)]
    draws = 0
    while len(poses) < n_robots:
        if draws >= MAX_CANDIDATES:
            raise PoseError(
                f"no room for {n_robots} robots within {radius_m:g} m of the start "
                f"({base_pose[0]:.2f}, {base_pose[1]:.2f}) on map {occ_map.name!r}"
            )
        draws += 1
        r = radius_m * math.sqrt(float(rng.uniform()))
        a = float(rng.uniform(-math.pi, math.pi))
        theta = float(rng.uniform(-math.pi, math.pi))
        x, y = bx + r * math.cos(a), by + r * math.sin(a)
        if not sim.is_pose_free(x, y) or labels[world_to_grid(x, y, res)] != base_label:
            continue
        if min(math.hypot(x - px, y - py) for px, py in placed) < min_gap:
            continue
        placed.append((x, y))
        mx, my = sim.sim_to_map(x, y)
        poses.append((mx, my, theta))
    return poses
