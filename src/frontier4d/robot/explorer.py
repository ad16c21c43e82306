"""The robot-side explorer: the next exploration goal from a live SLAM map, with any policy of the library.

:class:`Explorer` takes the robot's occupancy grid (``nav_msgs/OccupancyGrid`` semantics, any resolution,
map frame per REP 103) and pose at every update and answers a :class:`GoalResult`: the next goal
``(x, y, yaw)`` in the map frame with its planned path, or done. Between updates it keeps what a robot
needs (explore_lite's behaviour, with the simulator's decision rules):

* **One decision at a time.** A goal chosen by the policy (reason ``"frontier"``) is kept (``"committed"``)
  until the simulator's decision would end (:mod:`frontier4d.planning.follower`): the robot is within
  ``goal_tolerance_m`` of it, its frontier cell has no unknown neighbour left, ``replan_area_m2`` of new
  area became known since it was chosen (the paper's stop rule), it is no longer reachable, or it was
  reported failed. Then the policy chooses again, reading the previous goal as the simulator's
  ``last_goal_rc`` (the committed tours and the shipped dgcnn weights use it).
* **A blacklist that never ends exploration wrongly** (issue 27): :meth:`Explorer.report_failure` marks the
  frontier cells within ``blacklist_radius_m`` of the failed goal, not a whole frontier group; an entry is
  dropped again once ``blacklist_change_m2`` of the map around it has changed (new cells known, or cells
  that changed class), as explore_lite retries a goal when the map near it changes.
* **Done only when true**: ``done`` with reason ``"explored"`` when the map has no free cell next to an
  unknown one, ``"no_reachable_frontier"`` when frontier cells remain but none the robot can reach (or every
  one is blacklisted); with ``return_to_init`` the first such result carries one last goal, the first pose
  seen (reason ``"return_to_init"``), while the robot is farther than ``goal_tolerance_m`` from it.

The map is brought to the policy's resolution (the simulator's 1/16 m) conservatively
(:func:`frontier4d.robot.grid.resample_belief`: any occupied source cell makes its policy cell occupied)
with a ring of unknown cells around it (a free cell on the map's edge is a frontier), and the policy runs
on a :class:`~frontier4d.robot.livemap.LiveMap`. The goal is then checked on the robot's own grid: it is a
known-free cell whose centre is at least ``robot_radius_m`` from the centre of every occupied cell, reachable
in the policy's C-space (the robot's disc on known free cells), within ``goal_search_m`` of the frontier
cell the policy chose; the nearest such cell to it is the goal.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from scipy import ndimage

from frontier4d.config import EnvConfig, SimConfig, StateConfig
from frontier4d.errors import ConfigError, Frontier4DError, MapError, PoseError
from frontier4d.grid import FREE, UNKNOWN, mask_bbox
from frontier4d.mapping import build_state
from frontier4d.mapping.dial import coarse_distances_between
from frontier4d.robot.grid import (
    GridGeometry,
    check_finite,
    check_grid,
    check_thresholds,
    resample_grid,
)
from frontier4d.robot.livemap import LiveMap
from frontier4d.sim.frames import Frame2D

PAD_CELLS = 1
"""Unknown cells added around the resampled grid on every side."""

UNSUPPORTED_POLICIES = {
    "ptour": "it reads the true map (privileged: a teacher for training, not a robot policy)",
    "cnn": "it drives with movement commands on LocalExplore-v0 crops, not frontier goals",
}
"""Registered policies that cannot run on a live map, with the reason."""

CSPACE_MARGIN_CELLS = 0.5
"""On a resampled grid the policy's C-space uses the robot's radius less this many policy cells: the
conservative resampling grows every obstacle by up to one cell (half a cell on average), and with the
full radius on top narrow passages a real SLAM map leaves (furniture speckle, ragged walls) close. Goals
keep the full radius, checked on the robot's own grid."""

COMMIT_SLACK_CELLS = 1
"""A committed goal and its frontier are looked for this many policy cells around their old places: a
grown map's new origin moves the policy cells by a fraction of a cell, and the resampling with them."""

MAX_GOAL_TRIES = 8
"""Policy choices per update whose frontier has no clear goal cell near it before the update gives up."""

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


class OccupancyGridMsgLike(Protocol):
    """What :meth:`Explorer.from_msg` reads of a ``nav_msgs/OccupancyGrid`` (ROS 1, ROS 2 or rosbags):
    ``info.width``, ``info.height``, ``info.resolution``, ``info.origin.position.{x, y}``,
    ``info.origin.orientation.{x, y, z, w}`` and ``data`` (``width * height`` int8 values)."""

    info: Any
    data: Any


def quaternion_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rotation about +z, radians) of a unit quaternion."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def grid_from_msg(msg: Any) -> tuple[np.ndarray, float, tuple[float, float, float]]:
    """``(grid int8 [H, W], resolution_m, origin (x, y, yaw))`` of an OccupancyGrid-like message; a
    MapError when a field is missing or the data does not hold ``width * height`` cells."""
    try:
        info = msg.info
        width, height = int(info.width), int(info.height)
        res = float(info.resolution)
        pos, q = info.origin.position, info.origin.orientation
        origin = (float(pos.x), float(pos.y), quaternion_yaw(float(q.x), float(q.y), float(q.z), float(q.w)))
        data = msg.data
    except (AttributeError, TypeError, ValueError) as exc:
        raise MapError(
            f"not an OccupancyGrid message ({type(msg).__name__}: {exc}); expected info.width, info.height, "
            "info.resolution, info.origin and data"
        ) from None
    arr = np.asarray(data)
    if arr.dtype.kind not in "iu":
        try:
            arr = np.asarray(data, dtype=np.int16)
        except (TypeError, ValueError):
            raise MapError(f"OccupancyGrid data must be integers, got {arr.dtype}") from None
    arr = arr.reshape(-1)
    if width < 1 or height < 1 or arr.size != width * height:
        raise MapError(
            f"OccupancyGrid size does not match its metadata: info.width x info.height = {width} x {height} "
            f"= {width * height} cells, data has {arr.size}"
        )
    return arr.astype(np.int8, copy=False).reshape(height, width), res, origin


@dataclass
class _Goal:
    """The goal being driven to: map-frame goal and frontier points, when it was chosen."""

    xy: tuple[float, float]
    yaw: float
    frontier_xy: tuple[float, float]
    known_m2: float


@dataclass
class _BlacklistEntry:
    xy: tuple[float, float]
    signature: tuple[float, float]  # (known m^2, occupied m^2) around the entry at the failure


class Explorer:
    """Choose exploration goals on a live map (see the module docstring).

    Args:
        config: an :class:`ExplorerConfig` (default: ``stour``, the paper's robot and laser).
    """

    def __init__(self, config: ExplorerConfig | None = None) -> None:
        from frontier4d.policies import available_policies, make_policy

        cfg = config if config is not None else ExplorerConfig()
        if not isinstance(cfg, ExplorerConfig):
            raise ConfigError(f"config must be an ExplorerConfig, got {type(cfg).__name__}")
        self.config = cfg.validate()
        if cfg.policy in UNSUPPORTED_POLICIES:
            raise ConfigError(
                f"policy {cfg.policy!r} cannot run on a robot: {UNSUPPORTED_POLICIES[cfg.policy]}"
            )
        if cfg.policy not in available_policies():
            raise ConfigError(f"unknown policy {cfg.policy!r}; available: {', '.join(robot_policies())}")
        self.policy = make_policy(cfg.policy, **cfg.policy_kwargs)
        self.env_config = cfg.env_config()
        self.resolution_m = self.env_config.sim.resolution_m
        self.live = LiveMap(self.env_config, seed=cfg.seed)
        self.reset()

    # ------------------------------------------------------------------ API
    def reset(self) -> None:
        """Forget the blacklist, the current goal and the start pose (a new exploration run)."""
        self._goal: _Goal | None = None
        self._blacklist: list[_BlacklistEntry] = []
        self._init_pose: tuple[float, float, float] | None = None
        self._return_failed = False
        self._returning = False  # the last result was a return_to_init goal
        self.policy.reset(self.live, self.config.seed)

    @property
    def current_goal(self) -> tuple[float, float, float] | None:
        """The goal being driven to (map frame), None when there is none."""
        return None if self._goal is None else (*self._goal.xy, self._goal.yaw)

    @property
    def blacklist(self) -> list[tuple[float, float]]:
        """The map-frame points of the blacklist entries still in force."""
        return [e.xy for e in self._blacklist]

    def report_failure(self, goal_xy: tuple[float, float] | None = None) -> None:
        """The navigation stack failed to reach ``goal_xy`` (map frame; default: the current goal):
        blacklist the frontier cells within ``blacklist_radius_m`` of it and drop it as the current goal.
        The entry takes effect, and its map signature is taken, at the next :meth:`update`."""
        if goal_xy is None:
            if self._goal is None:
                raise ConfigError("report_failure(): there is no current goal; pass goal_xy")
            goal_xy = self._goal.xy
        try:
            given = tuple(goal_xy)
        except TypeError:
            raise ConfigError(f"goal_xy must be a map-frame point (x, y), got {goal_xy!r}") from None
        x, y = check_finite("goal_xy", given[:2], 2)
        init = self._init_pose
        if self._returning and math.hypot(x - init[0], y - init[1]) <= self.config.goal_tolerance_m:
            self._return_failed = True  # the way back failed: done without it, no blacklist
            return
        self._blacklist.append(_BlacklistEntry((x, y), (math.nan, math.nan)))
        if self._goal is not None and math.hypot(self._goal.xy[0] - x, self._goal.xy[1] - y) <= max(
            self.config.blacklist_radius_m, 1e-9
        ):
            self._goal = None

    def from_msg(self, msg: OccupancyGridMsgLike, robot_pose: tuple[float, float, float]) -> GoalResult:
        """:meth:`update` on a ``nav_msgs/OccupancyGrid``-like message (:func:`grid_from_msg`)."""
        grid, res, origin = grid_from_msg(msg)
        return self.update(grid, res, origin, robot_pose)

    def update(
        self,
        grid: np.ndarray,
        resolution_m: float,
        origin: tuple[float, float, float],
        robot_pose: tuple[float, float, float],
    ) -> GoalResult:
        """The next goal on the robot's current map.

        Args:
            grid: ``int8 [H, W]`` OccupancyGrid values (-1 unknown, 0..100), row-major from the origin,
                row 0 at the lowest y.
            resolution_m: metres per cell (any; resampled to the policy's 1/16 m).
            origin: map-frame pose ``(x, y, yaw)`` of cell (0, 0)'s outer corner.
            robot_pose: ``(x, y, yaw)`` of the robot in the map frame.

        Raises:
            MapError: a grid that is no 2-D integer array of -1..100, or a bad resolution.
            ConfigError: an origin or pose that is not three finite numbers.
            PoseError: a pose outside the map, on an occupied cell, or where the robot's disc fits nowhere
                near.
        """
        t0 = time.perf_counter()
        grid = check_grid(grid)
        try:
            res_ok = math.isfinite(float(resolution_m)) and float(resolution_m) > 0
        except (TypeError, ValueError):
            res_ok = False
        if not res_ok:
            raise MapError(
                f"resolution_m must be a finite number of metres per cell > 0, got {resolution_m!r}"
            )
        geo = GridGeometry(float(resolution_m), check_finite("origin", origin, 3), grid.shape)
        pose = check_finite("robot_pose", robot_pose, 3)
        cfg = self.config
        geo.check_pose(pose, grid, cfg.occupied_thresh)
        first = self._init_pose is None
        if first:
            self._init_pose = pose
        try:
            view = MapView(grid, geo, self.resolution_m, cfg.free_thresh, cfg.occupied_thresh)
            self._refresh_blacklist(view)
            result = self._decide(view, pose)
        except Frontier4DError:
            if first:  # a pose the explorer refused is not the start of the run
                self._init_pose = None
            raise
        self._returning = result.reason == "return_to_init"
        result.compute_ms = (time.perf_counter() - t0) * 1000.0
        return result

    # ------------------------------------------------------------------ internals
    def _refresh_blacklist(self, view: MapView) -> None:
        keep = []
        limit = self.config.blacklist_change_m2
        for e in self._blacklist:
            sig = view.signature(e.xy, self.config.blacklist_radius_m + 1.0)
            if math.isnan(e.signature[0]):
                keep.append(_BlacklistEntry(e.xy, sig))
            elif abs(sig[0] - e.signature[0]) + abs(sig[1] - e.signature[1]) < max(limit, 1e-12):
                keep.append(e)
        self._blacklist = keep

    def _state(self, view: MapView, pose: tuple[float, float, float]) -> Any:
        """The policy's :class:`~frontier4d.mapping.FrontierState` of this update: start frame = the first
        pose seen, blacklisted and too small frontier cells excluded."""
        cfg = self.config
        init = self._init_pose
        frame = Frame2D(*view.policy_world(init[0], init[1]), view.geo.yaw_to_grid(init[2]))
        resampled = not math.isclose(view.geo.resolution_m, self.resolution_m, rel_tol=1e-6)
        radius_m = cfg.robot_radius_m - (CSPACE_MARGIN_CELLS * self.resolution_m if resampled else 0.0)
        try:
            state = build_state(
                view.belief,
                view.policy_cell(pose[0], pose[1]),
                frame,
                self.resolution_m,
                self.env_config.state,
                max(radius_m, 0.0),
                excluded_frontier=self._excluded(view),
                exact_parents=False,  # the same state but the paths' tie-breaking, 3-4x faster
            )
        except PoseError:
            raise PoseError(
                f"robot pose ({pose[0]:g}, {pose[1]:g}): the robot's {cfg.robot_radius_m:g} m disc fits on "
                "no known free cell near it (inside an obstacle, or in unknown space?)"
            ) from None
        if cfg.coarse_tour_distances and radius_m >= self.resolution_m:
            state.stop_distances = functools.partial(coarse_distances_between, state.walkable_window)
        return state

    def _decide(self, view: MapView, pose: tuple[float, float, float]) -> GoalResult:
        cfg = self.config
        state = self._state(view, pose)
        base = {
            "explored_area_m2": view.free_area_m2,
            "n_frontier_cells": int(state.n_frontier),
            "compute_ms": 0.0,
            "policy": cfg.policy,
        }
        if state.n_frontier == 0:
            return self._finish(view, state, pose, base)
        committed = self._committed(view, state, pose)
        if committed is not None:
            return GoalResult(False, committed[0], committed[1], "committed", **base)
        for _ in range(MAX_GOAL_TRIES):
            prev = None if self._goal is None else view.policy_cell(*self._goal.xy)
            obs = self.live.set_map(view.belief, state, prev)
            row = int(self.policy.act(obs))
            if not 0 <= row < state.n_frontier:
                raise ConfigError(
                    f"policy {cfg.policy!r} chose row {row}, not one of the {state.n_frontier} frontier rows"
                )
            f_rc = tuple(int(v) for v in state.cells[row])
            goal_rc = self._goal_cell(view, state, f_rc)
            if goal_rc is not None:
                goal_xy = view.policy_to_map(*goal_rc)
                yaw = view.facing_unknown(f_rc, goal_rc, state, pose[2])
                self._goal = _Goal(goal_xy, yaw, view.policy_to_map(*f_rc), view.known_area_m2)
                return GoalResult(False, (*goal_xy, yaw), view.path_to(state, goal_rc), "frontier", **base)
            # no cell near it passes the checks on the robot's grid: blacklist it, choose among the rest
            self._blacklist.append(_BlacklistEntry(view.policy_to_map(*f_rc), (math.nan, math.nan)))
            self._refresh_blacklist(view)
            state = self._state(view, pose)
            base["n_frontier_cells"] = int(state.n_frontier)
            if state.n_frontier == 0:
                break
        return self._finish(view, state, pose, base)

    def _committed(self, view: MapView, state: Any, pose: tuple[float, float, float]):
        """(goal, path) when the current goal is still worth driving to, else None (the policy then chooses
        again, reading the goal as the previous decision's)."""
        g = self._goal
        if g is None:
            return None
        cfg = self.config
        goal_rc = view.nearest_reachable(state, view.policy_cell(*g.xy), COMMIT_SLACK_CELLS)
        f_rc = view.policy_cell(*g.frontier_xy)
        keep = (
            math.hypot(pose[0] - g.xy[0], pose[1] - g.xy[1]) > cfg.goal_tolerance_m
            and view.known_area_m2 - g.known_m2 < cfg.replan_area_m2
            and goal_rc is not None
            and view.has_unknown_near(f_rc, COMMIT_SLACK_CELLS + 1)
            and not self._is_blacklisted(g.frontier_xy)
            and bool(view.clear_points(np.array([g.xy]), cfg.robot_radius_m)[0])
        )
        if not keep:
            return None
        path = view.path_to(state, goal_rc)
        if not np.allclose(path[-1], g.xy):  # a grown map's new origin moved the cells by a fraction
            path = np.vstack([path, [g.xy]])
        return (*g.xy, g.yaw), path

    def _is_blacklisted(self, xy: tuple[float, float]) -> bool:
        r = self.config.blacklist_radius_m
        return any(math.hypot(xy[0] - e.xy[0], xy[1] - e.xy[1]) <= r for e in self._blacklist)

    def _excluded(self, view: MapView) -> np.ndarray | None:
        """``bool`` mask of the policy grid: cells that must not count as frontier cells (the blacklist's
        discs and the frontier groups shorter than ``min_frontier_size_m``), None when there is none."""
        cfg = self.config
        mask = None
        if self._blacklist:
            mask = np.zeros(view.belief.shape, dtype=bool)
            rad = cfg.blacklist_radius_m / self.resolution_m
            k = int(math.ceil(rad))
            yy, xx = np.mgrid[-k : k + 1, -k : k + 1]
            disc = yy**2 + xx**2 <= rad * rad + 1e-9
            for e in self._blacklist:
                r, c = view.policy_cell(*e.xy)
                view.stamp(mask, r, c, disc, k)
        min_cells = cfg.min_frontier_size_m / self.resolution_m
        if min_cells > 1:
            small = view.small_frontier_groups(min_cells)
            if small is not None:
                mask = small if mask is None else (mask | small)
        return mask

    def _goal_cell(self, view: MapView, state: Any, f_rc: tuple[int, int]) -> tuple[int, int] | None:
        """The reachable policy cell nearest ``f_rc`` (within ``goal_search_m``) whose centre is known free
        on the robot's grid with every occupied cell centre at least ``robot_radius_m`` away."""
        cfg = self.config
        k = int(math.ceil(cfg.goal_search_m / self.resolution_m))
        r0, r1, c0, c1 = state.window
        rows = np.arange(max(f_rc[0] - k, r0), min(f_rc[0] + k + 1, r1))
        cols = np.arange(max(f_rc[1] - k, c0), min(f_rc[1] + k + 1, c1))
        rr, cc = np.meshgrid(rows, cols, indexing="ij")
        rr, cc = rr.ravel(), cc.ravel()
        d2 = (rr - f_rc[0]) ** 2 + (cc - f_rc[1]) ** 2
        ok = (d2 <= k * k) & np.isfinite(state.dist_window[rr - r0, cc - c0])
        rr, cc, d2 = rr[ok], cc[ok], d2[ok]
        if rr.size == 0:
            return None
        order = np.lexsort((state.dist_window[rr - r0, cc - c0], d2))
        rr, cc = rr[order], cc[order]
        good = view.clear_goals(rr, cc, cfg.robot_radius_m)
        if not good.any():
            return None
        i = int(np.argmax(good))
        return int(rr[i]), int(cc[i])

    def _finish(self, view: MapView, state: Any, pose: tuple[float, float, float], base: dict) -> GoalResult:
        """The done result: explored or no reachable frontier; with ``return_to_init``, the way back."""
        self._goal = None
        reason = "no_reachable_frontier" if view.has_any_frontier() else "explored"
        cfg = self.config
        empty = np.zeros((0, 2))
        init = self._init_pose
        back = math.hypot(pose[0] - init[0], pose[1] - init[1]) <= cfg.goal_tolerance_m
        if not cfg.return_to_init or back or self._return_failed:
            return GoalResult(True, None, empty, reason, **base)
        rc = view.policy_cell(init[0], init[1])
        if view.reachable(state, rc) and view.clear_points(np.array([init[:2]]), cfg.robot_radius_m)[0]:
            goal = init
        else:  # the start is no longer clear (something stands there now): the nearest clear cell
            rc = self._goal_cell(view, state, rc)
            if rc is None:
                return GoalResult(True, None, empty, reason, **base)
            goal = (*view.policy_to_map(*rc), init[2])
        path = view.path_to(state, rc)
        if not np.allclose(path[-1], goal[:2]):
            path = np.vstack([path, [goal[:2]]])
        return GoalResult(True, goal, path, "return_to_init", **base)


class MapView:
    """One update's map: the robot's grid (``grid`` and its geometry, classes by the thresholds) and the
    policy's belief grid (``belief``, padded by :data:`PAD_CELLS`), with the conversions between them."""

    def __init__(
        self, grid: np.ndarray, geo: GridGeometry, policy_res_m: float, free_thresh: int, occupied_thresh: int
    ) -> None:
        self.grid, self.geo = grid, geo
        self.free_t, self.occ_t = free_thresh, occupied_thresh
        self.res = policy_res_m
        self.belief, n_free, n_occ = resample_grid(
            grid, geo.resolution_m, policy_res_m, free_thresh, occupied_thresh, PAD_CELLS, with_counts=True
        )
        cell_m2 = geo.resolution_m**2
        self.free_area_m2 = n_free * cell_m2
        self.known_area_m2 = (n_free + n_occ) * cell_m2

    def classes(self, a0: int, a1: int, b0: int, b1: int) -> tuple[np.ndarray, np.ndarray]:
        """(occupied, free) masks of the robot's grid on rows ``a0:a1``, columns ``b0:b1``."""
        g = self.grid[a0:a1, b0:b1]
        return g >= self.occ_t, (g >= 0) & (g <= self.free_t)

    # conversions: map frame <-> grid-frame metres <-> policy cells (padded) / policy world metres
    def policy_cell(self, x: float, y: float) -> tuple[int, int]:
        gx, gy = self.geo.map_to_grid(np.array([[x, y]]))[0]
        return int(math.floor(gy / self.res)) + PAD_CELLS, int(math.floor(gx / self.res)) + PAD_CELLS

    def policy_world(self, x: float, y: float) -> tuple[float, float]:
        """Map-frame point -> the policy grid's own metric frame (``frontier4d.grid``: padded grid)."""
        gx, gy = self.geo.map_to_grid(np.array([[x, y]]))[0]
        return float(gx + PAD_CELLS * self.res), float(gy + PAD_CELLS * self.res)

    def cells_to_map(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Centres of policy cells -> map-frame points ``(N, 2)``."""
        gx = (np.asarray(cols, dtype=np.float64) - PAD_CELLS + 0.5) * self.res
        gy = (np.asarray(rows, dtype=np.float64) - PAD_CELLS + 0.5) * self.res
        return self.geo.grid_to_map(np.stack([gx, gy], axis=1))

    def policy_to_map(self, r: int, c: int) -> tuple[float, float]:
        p = self.cells_to_map(np.array([r]), np.array([c]))[0]
        return float(p[0]), float(p[1])

    def path_to(self, state: Any, rc: tuple[int, int]) -> np.ndarray:
        cells = state.path_to(*rc)
        return self.cells_to_map(cells[:, 0], cells[:, 1])

    def nearest_reachable(self, state: Any, rc: tuple[int, int], k: int) -> tuple[int, int] | None:
        """``rc`` when reachable, else the reachable cell nearest it within ``k`` cells, else None."""
        best, best_d = None, math.inf
        for dr in range(-k, k + 1):
            for dc in range(-k, k + 1):
                cand = (rc[0] + dr, rc[1] + dc)
                if dr * dr + dc * dc < best_d and self.reachable(state, cand):
                    best, best_d = cand, dr * dr + dc * dc
        return best

    def reachable(self, state: Any, rc: tuple[int, int]) -> bool:
        r0, r1, c0, c1 = state.window
        return (
            r0 <= rc[0] < r1
            and c0 <= rc[1] < c1
            and bool(np.isfinite(state.dist_window[rc[0] - r0, rc[1] - c0]))
        )

    def has_unknown_near(self, rc: tuple[int, int], k: int = 1) -> bool:
        """Whether an unknown policy cell lies within ``k`` cells (Chebyshev) of ``rc``."""
        h, w = self.belief.shape
        r, c = rc
        if not (0 <= r < h and 0 <= c < w):
            return False
        return bool((self.belief[max(r - k, 0) : r + k + 1, max(c - k, 0) : c + k + 1] == UNKNOWN).any())

    def stamp(self, mask: np.ndarray, r: int, c: int, disc: np.ndarray, k: int) -> None:
        """``mask |= disc`` centred on ``(r, c)`` (``disc`` is ``(2k+1)^2``), clipped to the grid."""
        h, w = mask.shape
        a0, a1, b0, b1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
        if a0 < a1 and b0 < b1:
            mask[a0:a1, b0:b1] |= disc[a0 - r + k : a1 - r + k, b0 - c + k : b1 - c + k]

    def _frontier_cells(self) -> np.ndarray:
        """``bool`` policy grid: free cells with an unknown 8-neighbour (walkable or not); computed on
        the box of the free cells grown by one cell (none lies outside it)."""
        out = np.zeros(self.belief.shape, dtype=bool)
        box = mask_bbox(self.belief == FREE)
        if box is None:
            return out
        h, w = self.belief.shape
        r0, r1, c0, c1 = max(box[0] - 1, 0), min(box[1] + 1, h), max(box[2] - 1, 0), min(box[3] + 1, w)
        b = self.belief[r0:r1, c0:c1]
        near = ndimage.binary_dilation(b == UNKNOWN, structure=np.ones((3, 3), dtype=bool))
        out[r0:r1, c0:c1] = (b == FREE) & near
        return out

    def has_any_frontier(self) -> bool:
        return bool(self._frontier_cells().any())

    def small_frontier_groups(self, min_cells: float) -> np.ndarray | None:
        """``bool`` policy grid: the cells of the 8-connected frontier groups of fewer than ``min_cells``
        cells (on the free cells next to unknown ones), None when there is none."""
        f = self._frontier_cells()
        labels, n = ndimage.label(f, structure=np.ones((3, 3), dtype=bool))
        if n == 0:
            return None
        sizes = np.bincount(labels.ravel(), minlength=n + 1)
        small = sizes < min_cells
        small[0] = False
        return small[labels] if small.any() else None

    def signature(self, xy: tuple[float, float], half_m: float) -> tuple[float, float]:
        """(known m^2, occupied m^2) of the robot's grid in the square of half side ``half_m`` around the
        map-frame point ``xy`` (what the blacklist compares to notice a change near an entry)."""
        r, c = self.geo.cell_of(*xy)
        k = int(math.ceil(half_m / self.geo.resolution_m))
        h, w = self.grid.shape
        a0, a1, b0, b1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
        if a0 >= a1 or b0 >= b1:
            return 0.0, 0.0
        occupied, free = self.classes(a0, a1, b0, b1)
        occ = float(np.count_nonzero(occupied))
        known = occ + float(np.count_nonzero(free))
        m2 = self.geo.resolution_m**2
        return known * m2, occ * m2

    def clear_goals(self, rows: np.ndarray, cols: np.ndarray, radius_m: float) -> np.ndarray:
        """``bool [N]``: the policy cells whose centre lies on a free cell of the robot's grid, at least
        ``radius_m`` from the centre of every occupied cell."""
        return self.clear_points(self.cells_to_map(rows, cols), radius_m)

    def clear_points(self, xy: np.ndarray, radius_m: float) -> np.ndarray:
        """``bool [N]``: the map-frame points ``(N, 2)`` on a free cell of the robot's grid, at least
        ``radius_m`` from the centre of every occupied cell."""
        pts = self.geo.map_to_grid(xy)
        res = self.geo.resolution_m
        fr = np.floor(pts[:, 1] / res).astype(np.int64)
        fc = np.floor(pts[:, 0] / res).astype(np.int64)
        h, w = self.grid.shape
        inside = (fr >= 0) & (fr < h) & (fc >= 0) & (fc < w)
        ok = np.zeros(len(pts), dtype=bool)
        v = self.grid[fr[inside], fc[inside]]
        ok[inside] = (v >= 0) & (v <= self.free_t)
        if not ok.any():
            return ok
        k = int(math.ceil(radius_m / res)) + 2
        a0, a1 = max(int(fr[ok].min()) - k, 0), min(int(fr[ok].max()) + k + 1, h)
        b0, b1 = max(int(fc[ok].min()) - k, 0), min(int(fc[ok].max()) + k + 1, w)
        orr, occ = np.nonzero(self.grid[a0:a1, b0:b1] >= self.occ_t)
        if orr.size:
            oxy = np.stack([(occ + b0 + 0.5) * res, (orr + a0 + 0.5) * res], axis=1)
            idx = np.flatnonzero(ok)
            d2 = ((pts[idx, None, :] - oxy[None, :, :]) ** 2).sum(axis=2).min(axis=1)
            ok[idx] = d2 >= radius_m * radius_m
        return ok

    def facing_unknown(
        self, f_rc: tuple[int, int], goal_rc: tuple[int, int], state: Any, robot_yaw: float
    ) -> float:
        """Map-frame yaw at the goal: towards the unknown cells within 1 m of the frontier cell; without
        any, along the path's last step; without that, the robot's yaw."""
        k = int(round(1.0 / self.res))
        h, w = self.belief.shape
        r, c = f_rc
        a0, a1, b0, b1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
        ur, uc = np.nonzero(self.belief[a0:a1, b0:b1] == UNKNOWN)
        if ur.size:
            dy = float((ur + a0).mean() - goal_rc[0])
            dx = float((uc + b0).mean() - goal_rc[1])
            if dx or dy:
                return self.geo.yaw_to_map(math.atan2(dy, dx))
        path = state.path_to(*goal_rc)
        if len(path) >= 2:
            dy, dx = (path[-1] - path[-2]).astype(float)
            return self.geo.yaw_to_map(math.atan2(dy, dx))
        return float(robot_yaw)


def robot_policies() -> list[str]:
    """The registered policy names an :class:`Explorer` can run (all but :data:`UNSUPPORTED_POLICIES`)."""
    from frontier4d.policies import available_policies

    return [p for p in available_policies() if p not in UNSUPPORTED_POLICIES]


def with_policy(config: ExplorerConfig, policy: str, **policy_kwargs: Any) -> ExplorerConfig:
    """``config`` with another policy (and its options)."""
    return dataclasses.replace(config, policy=policy, policy_kwargs=dict(policy_kwargs))
