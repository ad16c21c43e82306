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
on a :class:`~frontier4d.robot.livemap.LiveMap`. The goal is then checked (:mod:`frontier4d.robot.mapview`):
it is a known-free cell of the robot's grid whose centre is at least ``robot_radius_m`` from the centre
of every occupied cell, clear by ``robot_radius_m`` on a 1/16 m planner's grid too, reachable in the
policy's C-space (the robot's disc on known free cells), within ``goal_search_m`` of the frontier cell
the policy chose; the nearest such cell to it is the goal. A frontier whose goal the robot already
stands at, facing it, is set aside (it cannot be seen from there).

The settings and the answer (:class:`ExplorerConfig`, :class:`GoalResult`) live in
:mod:`frontier4d.robot.explorerconfig`, the message reading in :mod:`frontier4d.robot.messages`; their
names are importable from here too.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from frontier4d.errors import ConfigError, Frontier4DError, MapError, PoseError
from frontier4d.grid import wrap_angle
from frontier4d.mapping import build_state
from frontier4d.mapping.dial import coarse_distances_between
from frontier4d.policies import available_policies, make_policy
from frontier4d.robot.explorerconfig import (
    REASONS,
    UNSUPPORTED_POLICIES,
    ExplorerConfig,
    GoalResult,
    robot_policies,
    with_policy,
)
from frontier4d.robot.grid import GridGeometry, check_finite, check_grid
from frontier4d.robot.livemap import LiveMap
from frontier4d.robot.mapview import PAD_CELLS, MapView
from frontier4d.robot.messages import OccupancyGridMsgLike, grid_from_msg, quaternion_yaw
from frontier4d.sim.frames import Frame2D

__all__ = [  # the API's names, also importable from here as before the split
    "PAD_CELLS",
    "REASONS",
    "UNSUPPORTED_POLICIES",
    "Explorer",
    "ExplorerConfig",
    "GoalResult",
    "MapView",
    "OccupancyGridMsgLike",
    "grid_from_msg",
    "quaternion_yaw",
    "robot_policies",
    "with_policy",
]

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


FACING_TOLERANCE_DEG = 45.0
"""A robot within ``goal_tolerance_m`` of a new goal and within this angle of its yaw stands at it."""


def _standing_at(
    pose: tuple[float, float, float], goal_xy: tuple[float, float], yaw: float, tol_m: float
) -> bool:
    """Whether the robot at ``pose`` already stands at the goal ``goal_xy`` facing ``yaw`` (map frame):
    driving there would see nothing new."""
    turn = abs(wrap_angle(yaw - pose[2]))
    near = math.hypot(pose[0] - goal_xy[0], pose[1] - goal_xy[1]) <= tol_m
    return near and turn <= math.radians(FACING_TOLERANCE_DEG)


class Explorer:
    """Choose exploration goals on a live map (see the module docstring).

    Args:
        config: an :class:`ExplorerConfig` (default: ``stour``, the paper's robot and laser).
    """

    def __init__(self, config: ExplorerConfig | None = None) -> None:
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

    def stage_times(
        self, grid: np.ndarray, resolution_m: float, origin: tuple[float, float, float], pose: tuple
    ) -> dict[str, float]:
        """Process-CPU milliseconds of the parts of one new decision from ``pose`` (after a
        :meth:`reset`; each part run once): reading and resampling the grid, the policy's state, the
        policy's choice, and the goal cell with its path (``frontier4d bench robot``'s stages)."""
        cfg = self.config
        self.reset()
        self._init_pose = tuple(float(v) for v in pose)
        t = [time.process_time()]
        geo = GridGeometry(float(resolution_m), origin, grid.shape)
        view = MapView(grid, geo, self.resolution_m, cfg.free_thresh, cfg.occupied_thresh)
        t.append(time.process_time())
        state = self._state(view, pose)
        t.append(time.process_time())
        row = int(self.policy.act(self.live.set_map(view.belief, state, None)))
        t.append(time.process_time())
        f_rc = tuple(int(v) for v in state.cells[row])
        goal = self._goal_cell(view, state, f_rc)
        view.path_to(state, goal)
        view.facing_unknown(f_rc, goal, state, pose[2])
        t.append(time.process_time())
        names = ("read_and_resample", "state", "policy", "goal_and_path")
        return {n: round((b - a) * 1e3, 1) for n, a, b in zip(names, t[:-1], t[1:], strict=True)}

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
                if not _standing_at(pose, goal_xy, yaw, cfg.goal_tolerance_m):
                    self._goal = _Goal(goal_xy, yaw, view.policy_to_map(*f_rc), view.known_area_m2)
                    return GoalResult(
                        False, (*goal_xy, yaw), view.path_to(state, goal_rc), "frontier", **base
                    )
            # no cell near it passes the checks on the robot's grid, or the robot stands at its goal already,
            # facing it, and the frontier is still there (its unknown side cannot be seen from the goal):
            # blacklist it, choose among the rest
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
            and bool(view.clear_policy_cells(*(np.array([v]) for v in goal_rc), cfg.robot_radius_m)[0])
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
        on the robot's grid with every occupied cell centre at least ``robot_radius_m`` away, on the
        robot's grid and on the policy's (:meth:`MapView.clear_policy_cells`)."""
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
        good[good] = view.clear_policy_cells(rr[good], cc[good], cfg.robot_radius_m)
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
