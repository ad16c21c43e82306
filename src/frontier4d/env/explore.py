"""The decision-level exploration environment: one action = one frontier choice (paper Sec. III-B, IV).

Each ``step(action)`` takes the index of a frontier point of the 4D cloud, plans to it (A* / Dijkstra
parents), tracks the path in primitive commands on the simulator until the paper's stop rule fires, and
returns the new cloud. Reward (paper Eq. 4-5, weights in :class:`frontier4d.config.RewardConfig`)::

    r_t = w_area * (newly known free area, m^2)
        + w_frontier * [number of frontier groups dropped]
        + r_action * (number of primitive movement commands)

``terminated`` when the explored ratio reaches ``EnvConfig.explored_ratio_goal`` (0.95) or no reachable
frontier is left; ``truncated`` after ``EnvConfig.max_decisions`` decisions. The observation is a
fixed-shape dict: the padded float32 ``points`` (x, y, b, d), the ``frontier_mask`` and ``valid_mask``, and
``group_size`` (float32: for a frontier row, the number of cells of its 8-connected frontier group,
counted on the full frontier set before any down-sampling; 0 for obstacle and padding rows). Exceeding
``EnvConfig.max_points`` is an error, never a silent crop.

``info`` holds numbers and fixed-shape float arrays (the shared keys of :mod:`frontier4d.env.common`:
``explored_ratio``, ``path_length_m``, ``path_at_goal_m`` (``inf`` until the goal is reached),
``start_pose``; and ``n_frontier_points``, ``n_frontier_groups``, ``n_points``, ``n_blacklisted_cells``,
``steps``, ``collisions``, ``decisions``; after a step ``invalid_action`` (bool)), so Gymnasium's vector
environments stack it into numeric arrays; the strings are ``map_name`` and, after a step,
``decision_end`` (why the decision ended: one of :data:`frontier4d.planning.follower.REASONS`, or
``"invalid_action"``). The final
step's ``info`` adds the episode's trajectory, decision points and explored curve as one
:class:`~frontier4d.env.common.EpisodeTrace` (``info["episode_trace"]``, or ``env.episode_trace()`` at
any time). A ``step`` after the episode has ended is an ``ActionError``.

Action masking: :meth:`ExploreEnv.action_masks` is the validity mask of the current observation (``bool
[max_points]``, True at the frontier rows), the method sb3-contrib's ``MaskablePPO`` looks for (it finds it
through wrappers and vector envs). An action that is not a frontier row is an ``ActionError`` by default;
for learners that cannot mask, ``invalid_action="nearest"`` or ``"penalty"`` makes it a legal move (see
:class:`ExploreEnv`). :func:`small_observation_config` is a configuration whose observation suits generic
learners (1,024 points, voxel down-sampled).

Every random choice (map, start pose, laser noise) comes from ``self.np_random``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from gymnasium import spaces

from frontier4d.config import EnvConfig, StateConfig, is_real
from frontier4d.env.common import DEFAULT_MAPS, SimEnvBase, as_int_action
from frontier4d.errors import ActionError, ConfigError
from frontier4d.mapping import FrontierState, build_state
from frontier4d.mapping.blacklist import FrontierBlacklist
from frontier4d.maps import OccupancyMap
from frontier4d.planning.follower import DecisionResult, execute_decision

OBS_BOUND = 1.0e5
"""Bound of the point coordinates in the observation space (metres; far beyond any real building)."""

__all__ = [
    "DEFAULT_MAPS",
    "INVALID_ACTION_MODES",
    "OBS_BOUND",
    "ExploreEnv",
    "FAILED_ENDS",
    "FrontierActionSpace",
    "blacklist_failed_goal",
    "failed_goal_blacklist",
    "goal_failed",
    "small_observation_config",
    "stuck_point",
]

INVALID_ACTION_MODES: tuple[str, ...] = ("error", "nearest", "penalty")
"""What :class:`ExploreEnv` does with an action that is not a frontier row (its ``invalid_action``)."""


GROUP_SIZE_BOUND = 1e9
"""Bound of ``group_size`` in the observation space (cells; far beyond any real map)."""


def frontier_group_sizes(state: FrontierState, n_max: int | None = None) -> np.ndarray:
    """``float32 [n_max]``: the cell count of each frontier row's group (full frontier set), 0 elsewhere."""
    n_max = state.n_points if n_max is None else n_max
    out = np.zeros(n_max, dtype=np.float32)
    nf = state.n_frontier
    if nf:
        counts = np.bincount(state.frontier_groups, minlength=state.n_frontier_groups)
        out[:nf] = counts[state.frontier_group_of_point[:nf]]
    return out


def small_observation_config(max_points: int = 1024, voxel_size_m: float = 0.5, **fields: Any) -> EnvConfig:
    """An :class:`EnvConfig` with a small observation for generic RL learners (MLP policies of
    Stable-Baselines3, torchrl): ``max_points`` rows (1,024: a flat observation of 7,168 numbers instead of
    57,344) and the cloud voxel down-sampled to one frontier and one obstacle point per ``voxel_size_m``
    square, so an episode on the default generated maps never exceeds the cap (at most 500 points on
    ``generated:0`` .. ``generated:15`` at 0.5 m; docs/rl.md has the command). Every other field is the
    paper's default unless given in ``fields`` (``EnvConfig`` field names).
    """
    state = fields.pop("state", None) or StateConfig()
    state = dataclasses.replace(state, voxel_size_m=voxel_size_m)
    return EnvConfig(max_points=max_points, state=state, **fields).validate()


def cloud_spaces(n: int) -> dict[str, spaces.Space]:
    """The observation spaces of the padded 4D cloud of ``n`` rows (``points``, ``frontier_mask``,
    ``valid_mask``, ``group_size``), as :class:`ExploreEnv` and the team env observe it."""
    return {
        "points": spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(n, 4), dtype=np.float32),
        "frontier_mask": spaces.MultiBinary(n),
        "valid_mask": spaces.MultiBinary(n),
        "group_size": spaces.Box(0.0, GROUP_SIZE_BOUND, shape=(n,), dtype=np.float32),
    }


def stuck_point(
    path: np.ndarray, final_rc: tuple[int, int], config: EnvConfig, resolution_m: float
) -> tuple[tuple[int, int], float, tuple[int, int]] | None:
    """Where a "stuck" decision could not get on (:meth:`FrontierBlacklist.add`'s ``stuck_at``): the
    path cell one linear step (along the path) beyond the path cell nearest the robot's final cell
    ``final_rc``, with the ``config.blacklist_block_m`` radius in cells; None when blocking is off or the
    path is empty. ``path`` is ``int [P, 2]`` (padded grid), ``resolution_m`` metres per cell."""
    if config.blacklist_block_m is None or len(path) == 0:
        return None
    p = np.asarray(path, dtype=np.float64)
    final = np.asarray(final_rc, dtype=np.float64)
    i = int(np.argmin(((p - final) ** 2).sum(axis=1)))
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    step_cells = config.sim.linear_step_m / resolution_m
    j = min(int(np.searchsorted(arc, arc[i] + step_cells)), len(p) - 1)
    cell = (int(path[j][0]), int(path[j][1]))
    return cell, config.blacklist_block_m / resolution_m, tuple(final_rc)


FAILED_ENDS = ("stuck", "unreachable")
"""The decision ends whose goal is blacklisted (with ``EnvConfig.blacklist_failed_goals``)."""


def failed_goal_blacklist(
    config: EnvConfig, shape: tuple[int, int], resolution_m: float
) -> FrontierBlacklist:
    """An empty blacklist of failed goals for a belief grid of ``shape`` with ``config``'s
    ``blacklist_radius_m``, ``blacklist_watch_m`` and ``blacklist_retry``."""
    return FrontierBlacklist(
        shape, resolution_m, config.blacklist_radius_m, config.blacklist_watch_m, config.blacklist_retry
    )


def goal_failed(config: EnvConfig, reason: str) -> bool:
    """Whether a decision that ended with ``reason`` blacklists its goal (:data:`FAILED_ENDS`, with
    ``config.blacklist_failed_goals``)."""
    return config.blacklist_failed_goals and reason in FAILED_ENDS


def blacklist_failed_goal(
    blacklist: FrontierBlacklist,
    config: EnvConfig,
    result: DecisionResult,
    goal_rc: tuple[int, int],
    cells: np.ndarray,
    path: np.ndarray,
    belief: np.ndarray,
    resolution_m: float,
) -> None:
    """Add the goal of a failed decision (:func:`goal_failed`) to ``blacklist``: ``cells`` its
    frontier group's cells, blocking where it got stuck on ``path`` (:func:`stuck_point`) when it ended
    ``"stuck"``."""
    stuck_at = stuck_point(path, result.final_rc, config, resolution_m) if result.reason == "stuck" else None
    blacklist.add(goal_rc, belief, cells, stuck_at)


class FrontierActionSpace(spaces.Discrete):
    """``Discrete(N_max)`` whose :meth:`sample` draws only valid actions (frontier rows) of the current
    observation; :meth:`contains` is the plain range check, validity is checked by the env.

    ``current_mask`` (``int8 [N_max]``, 1 at the frontier rows, set at every observation) is what
    :meth:`sample` masks with; :meth:`ExploreEnv.action_masks` returns the same mask as ``bool``.
    """

    def __init__(self, n: int, seed: int | None = None):
        super().__init__(n, seed=seed)
        self.current_mask: np.ndarray | None = None

    def sample(self, mask: np.ndarray | None = None, probability: np.ndarray | None = None) -> np.int64:
        if mask is None and probability is None and self.current_mask is not None and self.current_mask.any():
            mask = self.current_mask
        return super().sample(mask=mask, probability=probability)


class ExploreEnv(SimEnvBase):
    """Frontier-selection exploration (``frontier4d/Explore-v0``).

    Args:
        maps: map specs (anything :func:`frontier4d.maps.load_map` takes) or :class:`OccupancyMap`\\ s; one
            is drawn uniformly at every reset. ``None`` uses :data:`DEFAULT_MAPS`; a single spec or map is a
            list of one.
        config: the environment configuration (simulator, state, navigation, reward).
        render_mode: ``"rgb_array"`` or ``None``.
        invalid_action: what an action inside the action space (``0 <= a < max_points``) that is not a
            frontier row does. ``"error"`` (default, the paper's protocol): an ``ActionError``.
            ``"nearest"``: an obstacle row stands for the frontier point nearest to it (Euclidean in
            ``(x, y)``, ties to the lower row), a padding row for frontier row 0 (the frontier nearest to
            the robot by path distance); the decision then runs as usual. ``"penalty"``: the robot does
            not move, the reward is ``invalid_action_penalty``, and the step counts as a decision
            (towards ``max_decisions``, with ``decision_end == "invalid_action"``). In every mode
            ``info["invalid_action"]`` says whether the step's action was not a frontier row; an action
            outside the action space (negative, ``>= max_points``, not an integer) is always an
            ``ActionError``.
        invalid_action_penalty: the reward of an invalid action under ``invalid_action="penalty"``.

    Reset options:
        ``map``: a spec or :class:`OccupancyMap` to use for this episode (pins the map).
        ``start_pose``: ``(x_m, y_m, theta_rad)`` in the map's metric frame (pins the start).
        Any other key is a ConfigError; a reset that fails leaves no episode to step.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        maps: list[str | OccupancyMap] | tuple | None = None,
        config: EnvConfig | None = None,
        render_mode: str | None = None,
        invalid_action: str = "error",
        invalid_action_penalty: float = -1.0,
    ):
        if config is not None and not isinstance(config, EnvConfig):
            raise ConfigError(f"config must be an EnvConfig, got {type(config).__name__}")
        if invalid_action not in INVALID_ACTION_MODES:
            raise ConfigError(
                f"invalid_action must be one of {', '.join(INVALID_ACTION_MODES)}, got {invalid_action!r}"
            )
        penalty = invalid_action_penalty
        if not (is_real(penalty) and math.isfinite(penalty)):
            raise ConfigError(f"invalid_action_penalty must be a finite number, got {penalty!r}")
        self.invalid_action = invalid_action
        self.invalid_action_penalty = float(invalid_action_penalty)
        self.config = (config if config is not None else EnvConfig()).validate()
        self._init_maps(maps, render_mode, "ExploreEnv")
        n = self.config.max_points
        self.observation_space = spaces.Dict(cloud_spaces(n))
        self.action_space = FrontierActionSpace(n)
        self.state: FrontierState | None = None

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.state = None
        self._start_episode(options)
        self._decisions = 0
        self._decision_points: list[tuple[float, float]] = []
        self._blacklist = failed_goal_blacklist(self.config, self.sim.belief.shape, self.sim.resolution_m)
        self._n_blacklisted = 0  # cells the blacklist covers (counted when it changes, not per step)
        self._last_goal: tuple[int, int] | None = None
        self._update_state()
        self._check_goal()
        return self._obs(), self._info()

    def step(self, action):
        self._check_can_step()
        if self.state is None:
            raise ActionError("call reset() before step()")
        a = self._validate_action(action)
        invalid = a >= self.state.n_frontier
        if invalid and self.invalid_action == "penalty":
            return self._penalty_step()
        if invalid:  # "nearest"
            a = self._nearest_frontier_row(a)
        state = self.state
        goal_rc = tuple(int(v) for v in state.cells[a])
        groups_before = state.n_frontier_groups
        known_before = self.sim.known_free_cells()
        x, y, _ = self.sim.pose
        self._decision_points.append(self.sim.sim_to_map(x, y))
        result = execute_decision(
            self.sim,
            goal_rc,
            path := state.path_to(*goal_rc),
            self.config.nav,
            self.config.state,
            explored_goal=self.config.explored_ratio_goal,
            on_step=self._on_primitive_step,
        )
        self._decisions += 1
        self._last_goal = goal_rc
        if goal_failed(self.config, result.reason):
            cells = state.frontier_cells[state.frontier_groups == state.frontier_group_of_point[a]]
            sim = self.sim
            blacklist_failed_goal(
                self._blacklist, self.config, result, goal_rc, cells, path, sim.belief, sim.resolution_m
            )
        self._update_state()
        new_free_m2 = (self.sim.known_free_cells() - known_before) * self.sim.resolution_m**2
        rc = self.config.reward
        r_frontier = 1.0 if self.state.n_frontier_groups < groups_before else 0.0
        reward = (
            rc.area_weight_per_m2 * new_free_m2
            + rc.frontier_weight * r_frontier
            + rc.action_penalty * result.steps
        )
        terminated = self._check_goal() or self.state.n_frontier == 0
        truncated = (not terminated) and self._decisions >= self.config.max_decisions
        info = self._info()
        info["decision_end"] = result.reason
        info["invalid_action"] = bool(invalid)
        info = self._end_of_step(info, terminated, truncated)
        return self._obs(), float(reward), bool(terminated), bool(truncated), info

    def action_masks(self) -> np.ndarray:
        """``bool [max_points]``: True at the frontier rows of the current observation, the actions
        ``step`` takes (the interface of sb3-contrib's ``MaskablePPO``; all False once no frontier is
        left)."""
        if self.state is None:
            raise ActionError("call reset() before action_masks()")
        mask = np.zeros(self.config.max_points, dtype=bool)
        mask[: self.state.n_frontier] = True
        return mask

    @property
    def last_goal_rc(self) -> tuple[int, int] | None:
        """The goal cell ``(row, col)`` (padded grid, the state's) of the last decision, None before the
        first one of an episode: the robot's own memory of where it was driving (read by a tour with
        ``TourConfig.commit_m``)."""
        if self.sim is None:
            raise ActionError("call reset() before reading last_goal_rc")
        return self._last_goal

    # ------------------------------------------------------------------ internals
    def _update_state(self) -> None:
        sim = self.sim
        self.state = None  # until the new state fits: an env whose state overflowed needs a reset
        self._blacklist.refresh(sim.belief)
        self._n_blacklisted = self._blacklist.n_cells
        while True:
            state = build_state(
                sim.belief,
                sim.robot_cell,
                sim.start_frame,
                sim.resolution_m,
                self.config.state,
                sim.config.robot_radius_m,  # the episode's robot (EnvConfig.sensor_randomization)
                excluded_frontier=self._blacklist.mask,
                blocked=self._blacklist.blocked,
            )
            # blocks that shut the robot in are lifted (mapping.blacklist), then the state is rebuilt
            if state.n_frontier or not self._blacklist.clear_blocks():
                break
        n = len(state.points)
        if n > self.config.max_points:
            raise ConfigError(
                f"the state has {n} points, more than EnvConfig.max_points={self.config.max_points}; "
                "raise max_points or enable StateConfig.voxel_size_m"
            )
        self.state = state

    def _validate_action(self, action) -> int:
        try:
            a = as_int_action(action)
        except (TypeError, ValueError):
            raise ActionError(f"action must be an integer frontier index, got {action!r}") from None
        if np.ndim(action) not in (0,) and np.size(action) != 1:
            raise ActionError(f"action must be a single integer, got shape {np.shape(action)}")
        nf = self.state.n_frontier
        if nf == 0:
            raise ActionError("no frontier left to choose: the episode has ended; call reset()")
        if self.invalid_action == "error" and not 0 <= a < nf:
            raise ActionError(f"action {a} is not a frontier index: valid actions are 0..{nf - 1}")
        if not 0 <= a < self.config.max_points:
            raise ActionError(
                f"action {a} is outside the action space 0..{self.config.max_points - 1} "
                f"(frontier rows: 0..{nf - 1})"
            )
        return a

    def _nearest_frontier_row(self, a: int) -> int:
        """``invalid_action="nearest"``: the frontier row an obstacle or padding row ``a`` stands for."""
        state = self.state
        if a >= len(state.points):
            return 0
        xy = state.points[: state.n_frontier, :2]
        return int(np.argmin(np.sum((xy - state.points[a, :2]) ** 2, axis=1)))

    def _penalty_step(self):
        """``invalid_action="penalty"``: no movement, the penalty as reward, one more decision."""
        x, y, _ = self.sim.pose
        self._decision_points.append(self.sim.sim_to_map(x, y))
        self._decisions += 1
        truncated = self._decisions >= self.config.max_decisions
        info = self._info()
        info["decision_end"] = "invalid_action"
        info["invalid_action"] = True
        info = self._end_of_step(info, False, truncated)
        return self._obs(), self.invalid_action_penalty, False, bool(truncated), info

    def _obs(self) -> dict[str, np.ndarray]:
        n_max = self.config.max_points
        pts = self.state.points
        n = len(pts)
        points = np.zeros((n_max, 4), dtype=np.float32)
        points[:n] = pts
        frontier = np.zeros(n_max, dtype=np.int8)
        frontier[: self.state.n_frontier] = 1
        valid = np.zeros(n_max, dtype=np.int8)
        valid[:n] = 1
        self.action_space.current_mask = frontier.copy()
        return {
            "points": points,
            "frontier_mask": frontier,
            "valid_mask": valid,
            "group_size": frontier_group_sizes(self.state, n_max),
        }

    def _info(self) -> dict[str, Any]:
        sim = self.sim
        return {
            **self._base_info(),
            "n_frontier_points": int(self.state.n_frontier),
            "n_frontier_groups": int(self.state.n_frontier_groups),
            "n_points": int(len(self.state.points)),
            "n_blacklisted_cells": self._n_blacklisted,
            "steps": int(sim.steps),
            "collisions": int(sim.collisions),
            "decisions": int(self._decisions),
        }

    def _decision_array(self) -> np.ndarray:
        return np.asarray(self._decision_points, dtype=np.float64).reshape(-1, 2)
