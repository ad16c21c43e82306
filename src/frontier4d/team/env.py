"""The team exploration environment: one policy drives K robots (``frontier4d/TeamExplore-v0``).

A robot picks its next frontier when its own decision ends (asynchronous decisions): every
``step(action)`` gives the robot whose decision has ended (``info["robot"]``, :attr:`current_robot`)
a frontier row of its own 4D cloud, then the team moves, one primitive command per robot and tick
(:class:`~frontier4d.team.sim.TeamSimulator`), until the next robot's decision ends; that robot's cloud is
the next observation. At the start every robot decides in turn (robot 0 first) before the first tick.

* **A decision** is the single robot's (:func:`~frontier4d.planning.decision_commands`: A* / Dijkstra
  path, path tracking, the paper's 1 m^2 stop rule) run one command per tick. A forward step a teammate
  blocks waits; after ``TeamConfig.block_wait_ticks`` waits in a row the tracker is told the step was
  refused, as by a wall (it replans on its planning map and tries other headings; after four refusals
  in a row the decision ends ``"stuck"``). A goal whose decision ends ``"stuck"`` or ``"unreachable"`` is
  blacklisted for that robot by the single robot's rule (``EnvConfig.blacklist_failed_goals``,
  ``blacklist_radius_m``, ``blacklist_retry``, ``blacklist_watch_m``, ``blacklist_block_m``;
  :mod:`frontier4d.mapping.blacklist`, one blacklist per robot, retried when the robot's own map changes
  near the goal), unless the robot reaches it on its map without the teammates (they were in the way).
  ``blacklist_radius_m=None, blacklist_retry=False, blacklist_block_m=None`` is the whole frontier group
  for good, the rule the team results before these fields were read were measured with.
* **Planning map.** Every robot plans, tracks its path and builds its cloud on its planning map
  (:meth:`~frontier4d.team.sim.TeamSimulator.planning_belief`: its map with the teammates' discs
  marked occupied, updated every tick), so paths, replans and distances go around the teammates.
* **The cloud** of the deciding robot is the single robot's state X_t
  (:func:`~frontier4d.mapping.build_state`) of its planning map, in the team's frame (robot 0's start
  frame). A robot with no frontier row waits ``TeamConfig.idle_recheck_ticks`` ticks and looks again.
* **Observation**: the keys of ``frontier4d/Explore-v0`` (``points``, ``frontier_mask``, ``valid_mask``,
  ``group_size``), plus ``team_points`` ``float32 [2 * (MAX_ROBOTS - 1), 4]``: two rows per teammate, in
  robot order without the deciding robot: its position ``(x, y, 2, d)`` and its current goal
  ``(x, y, 3, d)`` (start-frame metres; the third channel is the point type: 1 frontier, 0 obstacle,
  2 teammate, 3 teammate goal; ``d`` the straight-line distance in metres from the deciding robot), and
  ``team_mask`` (1 on the rows in use). The shape does not depend on the team size.
* **Reward**: ``w_area`` x the team's newly known free area (m^2) + ``r_action`` x the commands all robots
  issued, since the previous step.
* ``terminated`` when the team's map reaches ``EnvConfig.explored_ratio_goal`` or no robot has a
  reachable frontier; ``truncated`` after ``EnvConfig.max_decisions`` x K decisions. ``info`` has
  ``robot``, ``robots``, ``explored_ratio``, ``makespan_m`` (the longest robot path when the team first
  knew the goal ratio, None before), ``team_path_m`` (the sum of the robots' paths then, None before),
  ``path_length_m`` (the longest robot path now), ``decisions``, ``ticks``, ``steps``, ``collisions``
  (wall-refused moves), ``contacts`` (robot pairs closer than two radii after a tick: always 0),
  ``blocked_ticks``, ``decision_end`` (after a step: why the last decision of the robot that acted ended,
  or ``"running"``).

Every random choice comes from ``self.np_random``: the map, robot 0's simulator seed (drawn first, as
``frontier4d/Explore-v0`` draws it: from the same start pose, a team of one is that environment bit for
bit), then the team's seed (teammate placement and the teammates' laser noise, one stream per robot
slot, so robot ``i``'s noise does not depend on the team size).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from frontier4d.config import EnvConfig
from frontier4d.env.common import SimEnvBase, as_int_action, check_reset_options
from frontier4d.env.explore import (
    OBS_BOUND,
    FrontierActionSpace,
    blacklist_failed_goal,
    cloud_spaces,
    failed_goal_blacklist,
    frontier_group_sizes,
    goal_failed,
)
from frontier4d.env.start_sampling import sample_start_pose
from frontier4d.errors import ActionError, ConfigError, PoseError
from frontier4d.mapping import FrontierState, build_state, walkable_map
from frontier4d.planning import DecisionResult, astar, decision_commands
from frontier4d.sim import StepResult
from frontier4d.team.sim import MAX_ROBOTS, RobotView, TeamSimulator
from frontier4d.team.starts import team_start_poses
from frontier4d.team.teamconfig import TeamConfig, TeamTrace
from frontier4d.viz.team import team_frame

TEAM_ROWS = 2 * (MAX_ROBOTS - 1)
"""Rows of ``team_points``: a position and a goal per teammate."""

TEAMMATE, TEAMMATE_GOAL = 2.0, 3.0
"""Point types (the third channel) of the ``team_points`` rows."""

RESET_OPTIONS = ("map", "start_pose", "start_poses")

WAIT = -1
"""The action with which the deciding robot waits instead of choosing a frontier (a team planner's
choice when its teammates, on their way, reach every frontier sooner): it stands still for
``TeamConfig.idle_recheck_ticks`` ticks, or until no teammate has a running decision, and decides
again. It is outside ``action_space`` (a learner never samples it)."""

REFUSED = StepResult(collided=True, new_known_cells=0)
"""What a robot's path tracker is told of a forward step a teammate has blocked for
``TeamConfig.block_wait_ticks`` ticks: a refused move (no wall collision is counted)."""


@dataclass
class _Decision:
    """One robot's running decision."""

    commands: Any  # the decision_commands generator
    pending: str
    goal_rc: tuple[int, int]
    group_cells: np.ndarray
    path_at_start_m: float
    path: np.ndarray
    waits: int = 0


class TeamExploreEnv(SimEnvBase):
    """K robots exploring one map, one frontier decision per step (module docstring).

    Args:
        maps: map specs or :class:`~frontier4d.maps.OccupancyMap` s (one drawn per reset; None: the
            generated default maps).
        config: the single robot's settings (simulator, state, navigation, reward, goal ratio), for
            every robot.
        team: the team (:class:`TeamConfig`); ``robots`` overrides ``team.robots``.
        render_mode: ``"rgb_array"`` or None.

    Reset options: ``map``; ``start_pose`` (robot 0's, the base: teammates are placed around it,
    :func:`~frontier4d.team.starts.team_start_poses`); ``start_poses`` (one pose per robot, map frame).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 8}

    def __init__(
        self,
        maps: Any = None,
        config: EnvConfig | None = None,
        team: TeamConfig | None = None,
        robots: int | None = None,
        render_mode: str | None = None,
    ):
        if config is not None and not isinstance(config, EnvConfig):
            raise ConfigError(f"config must be an EnvConfig, got {type(config).__name__}")
        if team is not None and not isinstance(team, TeamConfig):
            raise ConfigError(f"team must be a TeamConfig, got {type(team).__name__}")
        team = team if team is not None else TeamConfig()
        if robots is not None:
            team = dataclasses.replace(team, robots=robots)
        self.team_config = team.validate()
        self.config = (config if config is not None else EnvConfig()).validate()
        self._init_maps(maps, render_mode, "TeamExploreEnv")
        n = self.config.max_points
        self.observation_space = spaces.Dict(
            {
                **cloud_spaces(n),
                "team_points": spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(TEAM_ROWS, 4), dtype=np.float32),
                "team_mask": spaces.MultiBinary(TEAM_ROWS),
            }
        )
        self.action_space = FrontierActionSpace(n)
        self.team: TeamSimulator | None = None
        self.state: FrontierState | None = None
        self.current_robot = 0

    @property
    def n_robots(self) -> int:
        return self.team_config.robots

    @property
    def ended(self) -> bool:
        """Whether the episode has ended (also right after a reset whose start scans reached the goal,
        or left no robot a frontier: then there is nothing to step)."""
        return bool(self._ended)

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.team = None
        self.sim = None
        self.state = None
        self._ended = False
        options = self._check_options(options)
        if options.get("map") is not None:
            self.occ_map = self._get_map(options["map"])
        else:
            self.occ_map = self._get_map(self._map_specs[int(self.np_random.integers(len(self._map_specs)))])
        k = self.n_robots
        sim_rng = np.random.default_rng(self.np_random.integers(0, 2**63 - 1))
        slots = np.random.SeedSequence(int(self.np_random.integers(0, 2**63 - 1))).spawn(MAX_ROBOTS)
        poses = options.get("start_poses")
        if poses is not None:
            poses = [tuple(p) for p in poses]
        else:
            base = options.get("start_pose")
            if base is None:  # drawn from robot 0's stream, as Simulator.reset draws it
                base = sample_start_pose(self.occ_map, self.config.sim, sim_rng)
            tc = self.team_config
            poses = team_start_poses(
                self.occ_map,
                self.config.sim,
                base,
                k,
                np.random.default_rng(slots[0]),
                tc.start_radius_m,
                tc.start_gap_m,
            )
        rngs = [sim_rng] + [np.random.default_rng(slots[i]) for i in range(1, k)]
        team = TeamSimulator(self.occ_map, self.config.sim, rngs, self.team_config.comm_range_m)
        team.reset(poses)
        self.team = team
        self._views = [team.robot(i) for i in range(k)]
        self._start_poses_map = [tuple(float(v) for v in p) for p in poses]
        self._decisions: list[_Decision | None] = [None] * k
        self._idle_until = [0] * k
        self._waiting = [False] * k
        self._in_way = [False] * k
        self._blacklists = [
            failed_goal_blacklist(self.config, team.gt.shape, team.resolution_m) for _ in range(k)
        ]
        self._last_goal: list[tuple[int, int] | None] = [None] * k
        self._n_decisions = 0
        self._commands = 0
        self._reasons: dict[str, int] = {}
        self._decision_points: list[list[tuple[float, float]]] = [[] for _ in range(k)]
        self._curve: list[tuple[float, float, float]] = [(0.0, 0.0, team.explored_ratio())]
        self._makespan: float | None = None
        self._team_path: float | None = None
        self._last_end = "running"
        self._check_goal()
        outcome = self._advance()
        if outcome is not None:
            self._ended = True
        return self._obs(), self._info()

    def step(self, action):
        self._check_can_step()
        if self.state is None:
            raise ActionError("call reset() before step()")
        if isinstance(action, (int, np.integer)) and not isinstance(action, bool) and action == WAIT:
            return self._wait_step()
        a = self._validate_action(action)
        r = self.current_robot
        self._waiting[r] = False
        self._in_way[r] = False
        state = self.state
        goal = tuple(int(v) for v in state.cells[a])
        view = self._views[r]
        self._decision_points[r].append(self.team.sim_to_map(*view.pose[:2]))
        known = self.team.known_free_cells()
        commands = self._commands
        group = state.frontier_group_of_point[a]
        cells = state.frontier_cells[state.frontier_groups == group]
        path = state.path_to(*goal)
        gen = decision_commands(
            view,
            goal,
            path,
            self.config.nav,
            self.config.state,
            explored_goal=self.config.explored_ratio_goal,
        )
        self._n_decisions += 1
        self._last_goal[r] = goal
        self._last_end = "running"
        try:
            first = next(gen)
        except StopIteration as stop:
            self._finish(r, stop.value, goal, cells, path)
        else:
            self._decisions[r] = _Decision(gen, first, goal, cells, float(view.path_length_m), path)
        return self._move_on(known, commands)

    def _wait_step(self):
        """:data:`WAIT`: the deciding robot stands for ``idle_recheck_ticks`` ticks (a decision that
        counts towards ``max_decisions``, with no goal)."""
        r = self.current_robot
        known, commands = self.team.known_free_cells(), self._commands
        self._idle_until[r] = self.team.ticks + self.team_config.idle_recheck_ticks
        self._waiting[r] = True
        self._n_decisions += 1
        self._reasons["wait"] = self._reasons.get("wait", 0) + 1
        self._last_end = "wait"
        return self._move_on(known, commands)

    def _move_on(self, known: int, commands: int):
        """The rest of a step: the team moves until the next decision; the step's reward and info."""
        outcome = self._advance()
        new_m2 = (self.team.known_free_cells() - known) * self.team.resolution_m**2
        rc = self.config.reward
        reward = rc.area_weight_per_m2 * new_m2 + rc.action_penalty * (self._commands - commands)
        terminated = outcome is not None
        truncated = (not terminated) and self._n_decisions >= self.config.max_decisions * self.n_robots
        info = self._info()
        info["decision_end"] = self._last_end
        if terminated or truncated:
            self._ended = True
            self._close_decisions()
            info["episode_trace"] = self.episode_trace()
        return self._obs(), float(reward), bool(terminated), bool(truncated), info

    def action_masks(self) -> np.ndarray:
        """``bool [max_points]``: True at the deciding robot's frontier rows (sb3-contrib's masking hook)."""
        mask = np.zeros(self.config.max_points, dtype=bool)
        if self.state is not None:
            mask[: self.state.n_frontier] = True
        return mask

    @property
    def last_goal_rc(self) -> tuple[int, int] | None:
        """The deciding robot's previous goal cell (its own memory; read by ``TourConfig.commit_m``)."""
        if self.team is None:
            raise ActionError("call reset() before reading last_goal_rc")
        return self._last_goal[self.current_robot]

    def team_goals(self) -> list[tuple[int, int] | None]:
        """Every robot's current goal cell (padded grid), None for a robot without a running decision."""
        return [None if d is None else d.goal_rc for d in self._decisions]

    def robot_cells(self) -> list[tuple[int, int]]:
        return self.team.robot_cells()

    # ------------------------------------------------------------------ the team's clock
    def _advance(self) -> str | None:
        """Move the team until a robot must decide (None; :attr:`state` is its cloud) or the episode ends
        (``"explored"`` or ``"no_frontier"``)."""
        k = self.n_robots
        while True:
            if self._check_goal():
                return "explored"
            for r in range(k):
                if self._decisions[r] is None and self._idle_until[r] <= self.team.ticks:
                    state = self._build_state(r)
                    if state.n_frontier:
                        self.current_robot = r
                        self.sim = self._views[r]
                        self.state = state
                        return None
                    self._idle_until[r] = self.team.ticks + self.team_config.idle_recheck_ticks
            if all(d is None for d in self._decisions):
                if any(self._waiting):  # a robot waited for teammates that have all stopped: decide now
                    self._waiting = [False] * k
                    self._idle_until = [self.team.ticks] * k
                    continue
                return "no_frontier"  # nobody moves, so nothing can change
            self._tick()

    def _tick(self) -> None:
        commands = [None if d is None else d.pending for d in self._decisions]
        out = self.team.step(commands)
        if any(self._waiting) and any(out.blocked):
            self._release_blockers(out.blocked)
        for r, d in enumerate(self._decisions):
            if d is None:
                continue
            result = out.results[r]
            if out.blocked[r]:
                d.waits += 1
                if d.waits < self.team_config.block_wait_ticks:
                    continue
                result = REFUSED  # the tracker learns the step is refused: it replans, tries other headings
            else:
                self._commands += 1
            d.waits = 0
            try:
                d.pending = d.commands.send(result)
            except StopIteration as stop:
                self._finish(r, stop.value, d.goal_rc, d.group_cells, d.path)
        paths = self.team.path_lengths_m()
        ratio = self.team.explored_ratio()
        self._curve.append((float(paths.max()), float(paths.sum()), float(ratio)))

    def in_the_way(self, robot: int) -> bool:
        """Whether ``robot`` stood, waiting, in a teammate's way since its last frontier decision (its
        wait then ended at once; a planner should not let it wait again)."""
        return bool(self._in_way[robot])

    def _release_blockers(self, blocked: list[bool]) -> None:
        """End the wait of every waiting robot close enough to have refused a blocked teammate's step."""
        xy = self.team.positions()
        reach = 2.0 * self.config.sim.robot_radius_m + self.config.sim.linear_step_m + 1e-6
        for r, b in enumerate(blocked):
            if not b:
                continue
            for j in range(self.n_robots):
                if j != r and self._waiting[j] and float(np.hypot(*(xy[j] - xy[r]))) <= reach:
                    self._waiting[j] = False
                    self._in_way[j] = True
                    self._idle_until[j] = self.team.ticks

    def _finish(
        self, r: int, result: DecisionResult, goal: tuple[int, int], cells: np.ndarray, path: np.ndarray
    ) -> None:
        self._decisions[r] = None
        self._reasons[result.reason] = self._reasons.get(result.reason, 0) + 1
        if r == self.current_robot:
            self._last_end = result.reason
        if goal_failed(self.config, result.reason) and not self._teammates_in_the_way(r, goal):
            own = self.team.sims[r]
            blacklist_failed_goal(
                self._blacklists[r], self.config, result, goal, cells, path, own.belief, own.resolution_m
            )

    def _teammates_in_the_way(self, r: int, goal: tuple[int, int]) -> bool:
        """Whether robot ``r`` reaches ``goal`` on its map without the teammates' discs (then a failed
        decision was the teammates' doing, and the goal is not blacklisted)."""
        if self.n_robots == 1:
            return False
        sim = self.team.sims[r]
        radius = (
            self.config.sim.robot_radius_m / sim.resolution_m if self.config.state.inflate_obstacles else 0.0
        )
        try:
            path, _ = astar(walkable_map(sim.belief, radius), sim.robot_cell, goal)
        except PoseError:
            return False
        return path is not None

    def _close_decisions(self) -> None:
        for d in self._decisions:
            if d is not None:
                d.commands.close()
        self._decisions = [None] * self.n_robots

    def _check_goal(self) -> bool:
        done = self.team.explored_ratio() >= self.config.explored_ratio_goal
        if done and self._makespan is None:
            paths = self.team.path_lengths_m()
            self._makespan = float(paths.max())
            self._team_path = float(paths.sum())
        return done

    def _build_state(self, r: int) -> FrontierState:
        view = self._views[r]
        belief = view.belief  # the planning map: the teammates' discs are occupied
        bl = self._blacklists[r]
        bl.refresh(self.team.sims[r].belief)  # its own map: the teammates' moving discs are no change
        state = build_state(
            belief,
            view.robot_cell,
            self.team.frame,
            self.team.resolution_m,
            self.config.state,
            self.config.sim.robot_radius_m,
            excluded_frontier=bl.mask,
            blocked=bl.blocked,
        )
        if len(state.points) > self.config.max_points:
            raise ConfigError(
                f"the state has {len(state.points)} points, more than EnvConfig.max_points="
                f"{self.config.max_points}; raise max_points or enable StateConfig.voxel_size_m"
            )
        return state

    # ------------------------------------------------------------------ observation and info
    def _check_options(self, options: Any) -> dict:
        options = check_reset_options(options, RESET_OPTIONS)
        if options.get("start_poses") is not None and options.get("start_pose") is not None:
            raise ConfigError(
                "give the reset option start_pose (the base) or start_poses (every robot), not both"
            )
        return dict(options)

    def _validate_action(self, action) -> int:
        try:
            a = as_int_action(action)
        except (TypeError, ValueError):
            raise ActionError(f"action must be an integer frontier index, got {action!r}") from None
        nf = self.state.n_frontier
        if not 0 <= a < nf:
            raise ActionError(
                f"action {a} is not a frontier index of robot {self.current_robot}: "
                f"valid actions are 0..{nf - 1}"
            )
        return a

    def _obs(self) -> dict[str, np.ndarray]:
        n_max = self.config.max_points
        state = self.state
        points = np.zeros((n_max, 4), dtype=np.float32)
        frontier = np.zeros(n_max, dtype=np.int8)
        valid = np.zeros(n_max, dtype=np.int8)
        sizes = np.zeros(n_max, dtype=np.float32)
        if state is not None:
            n = len(state.points)
            points[:n] = state.points
            frontier[: state.n_frontier] = 1
            valid[:n] = 1
            sizes = frontier_group_sizes(state, n_max)
        self.action_space.current_mask = frontier.copy()
        team_points, team_mask = self._team_rows()
        return {
            "points": points,
            "frontier_mask": frontier,
            "valid_mask": valid,
            "group_size": sizes,
            "team_points": team_points,
            "team_mask": team_mask,
        }

    def _team_rows(self) -> tuple[np.ndarray, np.ndarray]:
        rows = np.zeros((TEAM_ROWS, 4), dtype=np.float32)
        mask = np.zeros(TEAM_ROWS, dtype=np.int8)
        if self.team is None:
            return rows, mask
        res = self.team.resolution_m
        xy = self.team.positions()
        me = xy[self.current_robot]
        goals = self.team_goals()
        slot = 0
        for j in range(self.n_robots):
            if j == self.current_robot:
                continue
            points = [(xy[j], TEAMMATE)]
            if goals[j] is not None:
                points.append(
                    (np.array([(goals[j][1] + 0.5) * res, (goals[j][0] + 0.5) * res]), TEAMMATE_GOAL)
                )
            for k, (p, kind) in enumerate(points):
                sx, sy = self.team.frame.world_to_start(p[None, :])[0]
                rows[2 * slot + k] = (sx, sy, kind, float(np.hypot(*(p - me))))
                mask[2 * slot + k] = 1
            slot += 1
        return rows, mask

    def _info(self) -> dict[str, Any]:
        team = self.team
        paths = team.path_lengths_m()
        return {
            "map_name": self.occ_map.name,
            "robot": int(self.current_robot),
            "robots": int(self.n_robots),
            "start_pose": tuple(float(v) for v in self._start_poses_map[0]),
            "explored_ratio": float(team.explored_ratio()),
            "makespan_m": self._makespan,
            "team_path_m": self._team_path,
            "path_length_m": float(paths.max()),
            "n_frontier_points": int(0 if self.state is None else self.state.n_frontier),
            "decisions": int(self._n_decisions),
            "ticks": int(team.ticks),
            "steps": int(sum(s.steps for s in team.sims)),
            "collisions": int(sum(s.collisions for s in team.sims)),
            "contacts": int(team.contacts),
            "blocked_ticks": int(sum(team.blocked_ticks)),
        }

    # ------------------------------------------------------------------ traces and render
    def episode_trace(self) -> TeamTrace:
        """The episode so far (:class:`TeamTrace`)."""
        if self.team is None:
            raise ActionError("call reset() before episode_trace()")
        team = self.team
        xy = np.stack(team.positions_per_tick)  # [T, K, 2], padded frame
        mx, my = team.sim_to_map(xy[..., 0], xy[..., 1])
        return TeamTrace(
            positions=np.stack([mx, my], axis=-1),
            start_poses=np.asarray(self._start_poses_map, dtype=np.float64),
            decision_points=[np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in self._decision_points],
            curve=np.asarray(self._curve, dtype=np.float64).reshape(-1, 3),
            decision_ends=dict(self._reasons),
        )

    def render(self):
        if self.render_mode != "rgb_array" or self.team is None:
            return None
        return team_frame(self.team)


__all__ = ["RESET_OPTIONS", "TEAM_ROWS", "TeamConfig", "TeamExploreEnv", "TeamTrace", "RobotView"]
