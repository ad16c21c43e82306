"""The team's settings (:class:`TeamConfig`) and what a team episode leaves behind (:class:`TeamTrace`),
for :class:`frontier4d.team.env.TeamExploreEnv` and the team evaluation."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from frontier4d.config import check_field_types
from frontier4d.errors import ConfigError
from frontier4d.team.sim import MAX_ROBOTS


@dataclass(frozen=True)
class TeamConfig:
    """The team: how many robots, how they share maps, how they start and wait for each other."""

    robots: int = 2
    """Team size K, 1 to ``MAX_ROBOTS`` (8)."""
    comm_range_m: float | None = None
    """None: one shared belief map (perfect merging); else each robot keeps its own map and maps merge
    between robots closer than this many metres."""
    start_radius_m: float = 1.5
    """Every robot starts within this distance of the base pose (robot 0's start)."""
    start_gap_m: float = 0.1
    """Clearance between the discs of robots at the start."""
    block_wait_ticks: int = 5
    """Ticks a robot waits behind a teammate before its tracker is told the step is refused."""
    idle_recheck_ticks: int = 10
    """Ticks a robot without a reachable frontier waits before it looks again."""

    def validate(self) -> TeamConfig:
        check_field_types(self)
        if not 1 <= self.robots <= MAX_ROBOTS:
            raise ConfigError(f"TeamConfig.robots must be 1 to {MAX_ROBOTS}, got {self.robots}")
        c = self.comm_range_m
        if c is not None and not (
            isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) and c > 0
        ):
            raise ConfigError(f"TeamConfig.comm_range_m must be a number > 0 or None, got {c!r}")
        if not (math.isfinite(self.start_radius_m) and self.start_radius_m > 0):
            raise ConfigError(f"TeamConfig.start_radius_m must be > 0, got {self.start_radius_m}")
        if not (math.isfinite(self.start_gap_m) and self.start_gap_m >= 0):
            raise ConfigError(f"TeamConfig.start_gap_m must be >= 0, got {self.start_gap_m}")
        for name in ("block_wait_ticks", "idle_recheck_ticks"):
            if getattr(self, name) < 1:
                raise ConfigError(f"TeamConfig.{name} must be >= 1, got {getattr(self, name)}")
        return self


@dataclass(frozen=True, eq=False)
class TeamTrace:
    """What a team episode has left behind, in the unpadded map's metric frame: ``positions``
    ``float64 [T + 1, K, 2]`` (every robot's position at the start and after every tick),
    ``start_poses`` ``[K, 3]``, ``decision_points`` (per robot ``[D_i, 2]``), ``curve`` ``[T + 1, 3]``
    (longest robot path m, summed path m, team explored ratio, after every tick) and ``decision_ends``
    (how many decisions ended for each reason)."""

    positions: np.ndarray
    start_poses: np.ndarray
    decision_points: list[np.ndarray]
    curve: np.ndarray
    decision_ends: dict[str, int]


__all__ = ["TeamConfig", "TeamTrace"]
