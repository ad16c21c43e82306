"""What an :class:`~frontier4d.robot.Explorer` is told and what it answers: :class:`ExplorerConfig` (the
policy, the robot, the thresholds, the rules between updates) and :class:`GoalResult` (one update's
goal, path and reason), with the policies a robot can run."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from frontier4d.config import EnvConfig, SimConfig, StateConfig
from frontier4d.errors import ConfigError
from frontier4d.policies import available_policies
from frontier4d.robot.grid import check_thresholds

UNSUPPORTED_POLICIES = {
    "ptour": "it reads the true map (privileged: a teacher for training, not a robot policy)",
    "cnn": "it drives with movement commands on LocalExplore-v0 crops, not frontier goals",
}
"""Registered policies that cannot run on a live map, with the reason."""

REASONS = ("frontier", "committed", "return_to_init", "explored", "no_reachable_frontier")
""":attr:`GoalResult.reason` values."""


@dataclass(frozen=True)
class ExplorerConfig:
    """How an :class:`Explorer` chooses goals. Lengths in metres, areas in square metres."""

    policy: str = "stour"
    """Any registered policy name (``frontier4d.policies.available_policies()``) but those in
    :data:`UNSUPPORTED_POLICIES`."""
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword options of the policy, e.g. ``{"checkpoint": "runs/x"}`` for a learned one."""
    robot_radius_m: float = 0.15
    """The robot's radius: the C-space inflation and the goal's clearance (Table 1: 0.15 m)."""
    laser_range_m: float = 2.0
    """The sensor the policy assumes (the cost and weight methods' information gain read it)."""
    laser_fov_deg: float = 180.0
    """See ``laser_range_m``."""
    free_thresh: int = 25
    """OccupancyGrid values ``0 .. free_thresh`` are free."""
    occupied_thresh: int = 65
    """Values ``occupied_thresh .. 100`` are occupied; the values between and ``-1`` are unknown."""
    min_frontier_size_m: float = 0.0
    """Frontier groups (8-connected frontier cells) shorter than this (cells x the policy's cell size)
    are not frontiers (explore_lite's ``min_frontier_size``; 0 = keep every one)."""
    return_to_init: bool = False
    """When done, one last goal: the first pose seen after construction or :meth:`Explorer.reset`."""
    replan_area_m2: float = 1.0
    """Keep a goal until this much new area became known since it was chosen (the paper's stop rule,
    ``NavConfig.map_change_stop_m2``); ``inf`` keeps it while it is a reachable frontier."""
    goal_tolerance_m: float = 0.3
    """The goal counts as reached within this distance (``NavConfig.goal_tolerance_m``)."""
    blacklist_radius_m: float = 0.5
    """:meth:`Explorer.report_failure` blacklists the frontier cells within this distance of the goal."""
    blacklist_change_m2: float = 0.25
    """A blacklist entry is dropped once this much of the map within ``blacklist_radius_m + 1 m`` of it
    has changed (cells newly known or of another class than at the failure)."""
    goal_search_m: float = 0.5
    """How far from the chosen frontier cell the goal may lie (the nearest cell that passes the checks)."""
    seed: int = 0
    """Seed of the policy's own randomness (``policy.reset(env, seed)``: random, cost, weight)."""
    coarse_tour_distances: bool = True
    """The tours' stop-to-stop distances (``stour``, ``dtour`` and the other tours, and dgcnn's tour
    channel) on a 2x coarser grid (:func:`frontier4d.mapping.dial.coarse_distances_between`): each
    off by a few cells, about 4x faster on a large map; the robot-to-stop distances, the frontier set
    and the goal checks stay exact. False: the simulator's exact distances. Used when the C-space
    radius is at least one policy cell (below that, exact)."""
    state: StateConfig | None = None
    """How the state is built (None: the paper's frontier set); ``EnvConfig.real_map().state`` drops the
    tiny frontier groups and wall slivers real SLAM maps leave."""

    def validate(self) -> ExplorerConfig:
        """``self``, or a ConfigError naming the first invalid field."""
        if not isinstance(self.policy, str) or not self.policy:
            raise ConfigError(f"ExplorerConfig.policy must be a policy name, got {self.policy!r}")
        if not isinstance(self.policy_kwargs, dict):
            raise ConfigError(f"ExplorerConfig.policy_kwargs must be a dict, got {self.policy_kwargs!r}")
        for name in ("robot_radius_m", "laser_range_m", "laser_fov_deg", "goal_tolerance_m"):
            _check_number(name, getattr(self, name), positive=True)
        for name in ("min_frontier_size_m", "blacklist_radius_m", "blacklist_change_m2", "goal_search_m"):
            _check_number(name, getattr(self, name), positive=False)
        if not (isinstance(self.replan_area_m2, (int, float)) and self.replan_area_m2 > 0):
            raise ConfigError(
                f"ExplorerConfig.replan_area_m2 must be > 0 (inf: never), got {self.replan_area_m2!r}"
            )
        if self.laser_fov_deg > 360:
            raise ConfigError(f"ExplorerConfig.laser_fov_deg must be <= 360, got {self.laser_fov_deg!r}")
        check_thresholds(self.free_thresh, self.occupied_thresh)
        if not isinstance(self.coarse_tour_distances, bool):
            raise ConfigError(
                "ExplorerConfig.coarse_tour_distances must be true or false, "
                f"got {self.coarse_tour_distances!r}"
            )
        if not isinstance(self.return_to_init, bool):
            raise ConfigError(
                f"ExplorerConfig.return_to_init must be true or false, got {self.return_to_init!r}"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ConfigError(f"ExplorerConfig.seed must be an integer, got {self.seed!r}")
        if self.state is not None and not isinstance(self.state, StateConfig):
            raise ConfigError(f"ExplorerConfig.state must be a StateConfig or None, got {self.state!r}")
        return self

    def env_config(self) -> EnvConfig:
        """The simulator settings the policy assumes (its resolution stays the simulator's 1/16 m)."""
        sim = SimConfig(
            robot_radius_m=float(self.robot_radius_m),
            laser_range_m=float(self.laser_range_m),
            laser_fov_deg=float(self.laser_fov_deg),
        )
        state = self.state if self.state is not None else StateConfig()
        return EnvConfig(sim=sim.validate(), state=state).validate()


def _check_number(name: str, v: Any, positive: bool) -> None:
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if not ok or (v <= 0 if positive else v < 0):
        bound = "> 0" if positive else ">= 0"
        raise ConfigError(f"ExplorerConfig.{name} must be a finite number {bound}, got {v!r}")


@dataclass
class GoalResult:
    """One answer of :meth:`Explorer.update`.

    Attributes:
        done: no reachable frontier is left (``reason`` says which way); a done result may still carry
            a goal: the way back to the start (``reason == "return_to_init"``).
        goal: ``(x, y, yaw)`` in the map frame (metres, radians; yaw faces the unknown side of the
            frontier), None when done with nothing left to drive to.
        path: ``float64 [N, 2]`` the planned path in map-frame metres, from near the robot to the goal
            (policy-resolution cell centres; empty without a goal).
        reason: one of :data:`REASONS`.
        explored_area_m2: known free area of the map.
        n_frontier_cells: reachable frontier cells (policy resolution, blacklisted ones excluded).
        compute_ms: wall time of the update.
        policy: the policy's name.
    """

    done: bool
    goal: tuple[float, float, float] | None
    path: np.ndarray
    reason: str
    explored_area_m2: float
    n_frontier_cells: int
    compute_ms: float
    policy: str = ""

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (``frontier4d next-goal --json``): ``{"done", "goal": {"x", "y", "yaw"} | null,
        "path": [[x, y], ...], "reason", "explored_area_m2", "n_frontier_cells", "compute_ms", "policy"}``."""
        goal = None
        if self.goal is not None:
            goal = {"x": float(self.goal[0]), "y": float(self.goal[1]), "yaw": float(self.goal[2])}
        return {
            "done": bool(self.done),
            "goal": goal,
            "path": [[float(x), float(y)] for x, y in np.asarray(self.path).reshape(-1, 2)],
            "reason": self.reason,
            "explored_area_m2": float(self.explored_area_m2),
            "n_frontier_cells": int(self.n_frontier_cells),
            "compute_ms": float(self.compute_ms),
            "policy": self.policy,
        }


def robot_policies() -> list[str]:
    """The registered policy names an :class:`Explorer` can run (all but :data:`UNSUPPORTED_POLICIES`)."""
    return [p for p in available_policies() if p not in UNSUPPORTED_POLICIES]


def with_policy(config: ExplorerConfig, policy: str, **policy_kwargs: Any) -> ExplorerConfig:
    """``config`` with another policy (and its options)."""
    return dataclasses.replace(config, policy=policy, policy_kwargs=dict(policy_kwargs))
