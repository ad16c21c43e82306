"""K robots on one map: the team simulator (issue 29, build item 1).

One ground truth, K robot poses and either one shared belief map (perfect merging, the default) or one
belief map per robot that merge when robots come within a communication range. Every robot is a
:class:`~frontier4d.sim.Simulator` of its own (the same laser, noise model and motion, the per-map arrays
shared between them, its own noise stream); the team only decides which commands run and keeps the
team's knowledge:

* **Ticks.** :meth:`TeamSimulator.step` takes one command per robot (``"F"``, ``"+"``, ``"-"`` or None =
  stay) and carries them out in robot order; every robot that moved or turned scans from its new pose.
  The robots' trackers see the results only after the whole tick (:class:`~frontier4d.team.env`), so
  the commands of one tick are simultaneous.
* **No robot passes through another.** A forward step is refused, and the robot waits where it is (no
  command, no scan, ``blocked`` in the tick's result), when its swept centre segment comes closer than
  two robot radii to another robot's centre: its position now, and for a robot that moved earlier in
  the tick also its position before. Walls refuse moves as on one robot (``Simulator.forward``).
  Robots are invisible to the lasers.
* **Knowledge.** ``team_belief`` is what the team knows together: the shared belief, or with a
  communication range the union of every robot's map (known beats unknown; a cell one robot saw free and
  another occupied is occupied). :meth:`explored_ratio` is its known free cells of robot 0's
  ``explorable`` cells (``SimConfig.explorable``; by default the start's free component) over their
  number (the single robot's rule), counted incrementally in a window around each scan.
* **Planning maps.** :meth:`TeamSimulator.planning_belief` is robot ``i``'s map (the shared one, or its
  own) with every teammate's disc marked OCCUPIED, kept up to date after every tick (in the windows the
  tick's scans and moves can have changed): what robot ``i`` plans, tracks paths and builds its cloud
  on, so its paths and replans go around the teammates where they stand. A team of one plans on its
  belief itself.
* **Communication range** (``comm_range_m``): after every tick the robots closer than that (Euclidean,
  through walls) form groups, transitively, and every robot of a group gets the merged map of the
  group. ``None`` is a shared map from the start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from frontier4d.config import SimConfig
from frontier4d.errors import ActionError, ConfigError, PoseError
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN, world_to_grid
from frontier4d.mapping import disc_offsets
from frontier4d.maps import OccupancyMap
from frontier4d.sim import Simulator, StepResult

MAX_ROBOTS = 8
"""The largest team (the observation reserves rows for ``MAX_ROBOTS - 1`` teammates)."""

COMMANDS = ("F", "+", "-")


def merge_beliefs(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """The union of two belief maps (``uint8 [H, W]``): a known cell beats an unknown one; a cell known
    FREE in one and OCCUPIED in the other is OCCUPIED. ``out`` may be ``a`` (merged in place)."""
    merged = np.where(a == UNKNOWN, b, a)
    merged[(a != b) & (a != UNKNOWN) & (b != UNKNOWN)] = OCCUPIED
    if out is None:
        return merged
    out[...] = merged
    return out


@dataclass(frozen=True)
class TickResult:
    """What one tick did: per robot the :class:`~frontier4d.sim.StepResult` of its command (None when it
    had none or waited), whether a teammate blocked its forward step, and the team's newly known free
    cells of the reachable space."""

    results: list[StepResult | None]
    blocked: list[bool]
    new_team_free_cells: int


class RobotView:
    """Robot ``index`` of a team, seen as one robot's simulator: what the path tracker
    (:func:`~frontier4d.planning.decision_commands`) and the single-robot policies read. ``belief`` is the
    robot's planning map (:meth:`TeamSimulator.planning_belief`: its map with the teammates' discs
    marked occupied), ``explored_ratio()`` and ``known_free_cells()`` the team's,
    ``start_frame`` the team's frame (robot 0's start); every other attribute is the robot's own
    :class:`~frontier4d.sim.Simulator` (``pose``, ``robot_cell``, ``path_length_m``, ``collisions``,
    ``steps``, ``trajectory``, ``config``, ``resolution_m``, ``gt``, ``sim_to_map``, ...)."""

    def __init__(self, team: TeamSimulator, index: int) -> None:
        self._team = team
        self.index = index
        self.sim = team.sims[index]

    def __getattr__(self, name: str) -> Any:
        return getattr(self.sim, name)

    @property
    def belief(self) -> np.ndarray:
        return self._team.planning_belief(self.index)

    @property
    def start_frame(self) -> Any:
        return self._team.frame

    def explored_ratio(self) -> float:
        return self._team.explored_ratio()

    def known_free_cells(self) -> int:
        return self._team.known_free_cells()

    def forward(self) -> StepResult:
        raise ActionError("a team robot moves through TeamSimulator.step, one command per robot and tick")

    rotate = forward


class TeamSimulator:
    """K laser-scanning robots exploring one occupancy grid (module docstring).

    Args:
        occ_map: the ground truth at the simulator resolution.
        config: the simulator settings, the same for every robot (paper Table 1 defaults).
        rngs: one generator per robot (its laser noise); the team size is ``len(rngs)``, 1 to
            :data:`MAX_ROBOTS`. Robot 0 with ``rngs[0]`` is exactly a single :class:`Simulator`.
        comm_range_m: None for a shared belief, else the communication range in metres (> 0).
    """

    def __init__(
        self,
        occ_map: OccupancyMap,
        config: SimConfig,
        rngs: list[np.random.Generator],
        comm_range_m: float | None = None,
    ) -> None:
        if not isinstance(rngs, (list, tuple)) or not 1 <= len(rngs) <= MAX_ROBOTS:
            raise ConfigError(f"a team has 1 to {MAX_ROBOTS} robots (one rng each), got {rngs!r}")
        if comm_range_m is not None and not (
            isinstance(comm_range_m, (int, float)) and math.isfinite(comm_range_m) and comm_range_m > 0
        ):
            raise ConfigError(f"comm_range_m must be a finite number > 0 or None, got {comm_range_m!r}")
        first = Simulator(occ_map, config, rngs[0])
        self.sims: list[Simulator] = [first]
        for rng in rngs[1:]:
            if not isinstance(rng, np.random.Generator):
                raise ConfigError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
            sim = first.copy()  # shares the per-map arrays (ground truth, C-space, labels)
            sim.rng = rng
            self.sims.append(sim)
        self.config = config
        self.comm_range_m = None if comm_range_m is None else float(comm_range_m)
        self.resolution_m = first.resolution_m
        self.map_name = first.map_name
        self.gt = first.gt
        self.team_belief = np.full(first.gt.shape, UNKNOWN, dtype=np.uint8)
        self.reachable_free = np.zeros(first.gt.shape, dtype=bool)
        self.explorable = self.reachable_free
        self._reachable_count = 1
        self._known_reach = 0
        self._known_free = 0
        self.frame = None
        self.ticks = 0
        self.contacts = 0
        self.blocked_ticks = [0] * len(rngs)
        self.positions_per_tick: list[np.ndarray] = []
        step_cells = int(math.ceil(config.linear_step_m / self.resolution_m)) + 1
        # how far (cells, Chebyshev) one command with its scan can change a belief around the robot's cell
        self._reach = int(math.ceil(config.laser_range_m / self.resolution_m)) + 3 + step_cells
        self._min_gap_m = 2.0 * config.robot_radius_m
        self._plan: list[np.ndarray] = []
        dr, dc = disc_offsets(config.robot_radius_m / self.resolution_m)
        self._disc = np.stack([dr, dc], axis=1)

    # ------------------------------------------------------------------ queries
    @property
    def n_robots(self) -> int:
        return len(self.sims)

    @property
    def shared(self) -> bool:
        """Whether the robots share one belief map (no communication range)."""
        return self.comm_range_m is None

    def robot(self, index: int) -> RobotView:
        """Robot ``index`` as one robot's simulator (:class:`RobotView`)."""
        return RobotView(self, index)

    def positions(self) -> np.ndarray:
        """``float64 [K, 2]``: every robot's ``(x_m, y_m)`` (padded simulator frame)."""
        return np.array([s.pose[:2] for s in self.sims], dtype=np.float64)

    def robot_cells(self) -> list[tuple[int, int]]:
        return [s.robot_cell for s in self.sims]

    def path_lengths_m(self) -> np.ndarray:
        """``float64 [K]``: every robot's path length so far."""
        return np.array([s.path_length_m for s in self.sims], dtype=np.float64)

    def planning_belief(self, index: int) -> np.ndarray:
        """Robot ``index``'s map with every teammate's disc (radius ``robot_radius_m``) marked OCCUPIED
        (module docstring); a team of one: its belief itself. Do not write into it."""
        return self.sims[index].belief if self.n_robots == 1 else self._plan[index]

    def explored_ratio(self) -> float:
        """Known free cells of the reachable free space in :attr:`team_belief` / that space's size."""
        return self._known_reach / self._reachable_count

    def known_free_cells(self) -> int:
        """FREE cells of :attr:`team_belief` (the whole grid)."""
        return self._known_free

    def sim_to_map(self, x, y):
        return self.sims[0].sim_to_map(x, y)

    # ------------------------------------------------------------------ episode
    def reset(self, start_poses: list) -> list[tuple[float, float, float]]:
        """Start an episode from one pose per robot (``(x_m, y_m, theta_rad)`` in the unpadded map's
        frame); every robot takes the start rotation scan. Returns the padded-frame poses.

        Raises:
            PoseError: a pose the simulator refuses, two robots closer than two radii, or a robot in
                another free component than robot 0.
        """
        if len(start_poses) != self.n_robots:
            raise PoseError(
                f"a team of {self.n_robots} robots needs {self.n_robots} start poses, got {len(start_poses)}"
            )
        poses = [sim.check_start_pose(p) for sim, p in zip(self.sims, start_poses, strict=True)]
        xy = np.array([p[:2] for p in poses])
        for i in range(len(poses)):
            for j in range(i):
                gap = float(np.hypot(*(xy[i] - xy[j])))
                if gap < self._min_gap_m:
                    raise PoseError(
                        f"robots {j} and {i} start {gap:.3f} m apart, closer than two robot radii "
                        f"({self._min_gap_m:g} m)"
                    )
        for i, sim in enumerate(self.sims):
            if sim.belief is self.team_belief or (i and sim.belief is self.sims[0].belief):
                sim.belief = np.full(self.gt.shape, UNKNOWN, dtype=np.uint8)  # reset scans into its own
            sim.reset(start_pose=start_poses[i])
        self.reachable_free = self.sims[0].reachable_free
        for i, sim in enumerate(self.sims[1:], 1):
            r, c = sim.robot_cell
            if not self.reachable_free[r, c]:
                raise PoseError(f"robot {i} starts in another free component than robot 0")
        # the cells the explored ratio counts: robot 0's (SimConfig.explorable; the start's free component)
        self.explorable = self.sims[0].explorable
        self._reachable_count = int(self.explorable.sum())
        union = self.sims[0].belief.copy()
        for sim in self.sims[1:]:
            merge_beliefs(union, sim.belief, out=union)
        if self.shared:
            self.team_belief = union
            for sim in self.sims:
                sim.belief = union
        else:
            self.team_belief = union
            self._communicate()
        self._known_free = int(np.count_nonzero(union == FREE))
        self._known_reach = int(np.count_nonzero((union == FREE) & self.explorable))
        self.frame = self.sims[0].start_frame
        if self.n_robots > 1:
            self._plan = [sim.belief.copy() for sim in self.sims]
            self._stamp_teammates()
        self.ticks = 0
        self.contacts = 0
        self.blocked_ticks = [0] * self.n_robots
        self.positions_per_tick = [self.positions()]
        return [sim.start_pose for sim in self.sims]

    # ------------------------------------------------------------------ one tick
    def step(self, commands: list[str | None]) -> TickResult:
        """One tick: robot ``i`` carries out ``commands[i]`` (``"F"``, ``"+"``, ``"-"``, or None to stay),
        in robot order; a forward step a teammate blocks is not carried out (module docstring)."""
        if self.frame is None:
            raise PoseError("the team has not been reset yet; call reset() first")
        if len(commands) != self.n_robots:
            raise ActionError(f"one command per robot: {self.n_robots} expected, got {len(commands)}")
        results: list[StepResult | None] = [None] * self.n_robots
        blocked = [False] * self.n_robots
        before = self.positions()
        now = before.copy()
        moved = np.zeros(self.n_robots, dtype=bool)
        new_team = 0
        changed: list[tuple[slice, slice]] = []
        for i, cmd in enumerate(commands):
            if cmd is None:
                continue
            if cmd not in COMMANDS:
                raise ActionError(f"robot {i}: unknown command {cmd!r}; use one of {', '.join(COMMANDS)}")
            sim = self.sims[i]
            if cmd == "F" and self._teammate_blocks(i, now, before, moved):
                blocked[i] = True
                self.blocked_ticks[i] += 1
                continue
            window = self._window(sim.robot_cell)
            changed.append(window)
            was_reach, was_free = self._count(window)
            results[i] = sim.forward() if cmd == "F" else sim.rotate(1 if cmd == "+" else -1)
            if not self.shared:
                box = self.team_belief[window]
                merge_beliefs(box, sim.belief[window], out=box)
            now_reach, now_free = self._count(window)
            new_team += now_reach - was_reach
            self._known_reach += now_reach - was_reach
            self._known_free += now_free - was_free
            now[i] = sim.pose[:2]
            moved[i] = True
        merged = self._communicate() if not self.shared else []
        if self.n_robots > 1:
            self._refresh_plans(changed, merged)
        self.ticks += 1
        self.contacts += self._count_contacts(now)
        self.positions_per_tick.append(now)
        return TickResult(results, blocked, new_team)

    def _teammate_blocks(self, i: int, now: np.ndarray, before: np.ndarray, moved: np.ndarray) -> bool:
        x, y, th = self.sims[i].pose
        seg = np.array([math.cos(th), math.sin(th)]) * self.config.linear_step_m
        others = [now[j] for j in range(self.n_robots) if j != i]
        others += [before[j] for j in range(self.n_robots) if j != i and moved[j]]
        if not others:
            return False
        rel = np.asarray(others) - np.array([x, y])
        t = np.clip(rel @ seg / float(seg @ seg), 0.0, 1.0)
        gap = np.hypot(*(rel - t[:, None] * seg).T)
        return bool((gap < self._min_gap_m - 1e-9).any())

    def _count_contacts(self, xy: np.ndarray) -> int:
        d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        iu = np.triu_indices(len(xy), 1)
        return int(np.count_nonzero(d[iu] < self._min_gap_m - 1e-6))

    def _window(self, cell: tuple[int, int]) -> tuple[slice, slice]:
        h, w = self.gt.shape
        r, c = cell
        k = self._reach
        return slice(max(r - k, 0), min(r + k + 1, h)), slice(max(c - k, 0), min(c + k + 1, w))

    def _count(self, window: tuple[slice, slice]) -> tuple[int, int]:
        free = self.team_belief[window] == FREE
        return int(np.count_nonzero(free & self.explorable[window])), int(np.count_nonzero(free))

    def _communicate(self) -> list[int]:
        """Merge the maps of every group of robots within the communication range (transitively);
        returns the robots whose map was merged."""
        xy = self.positions()
        k = self.n_robots
        group = list(range(k))

        def find(a: int) -> int:
            while group[a] != a:
                a = group[a]
            return a

        for i in range(k):
            for j in range(i):
                if float(np.hypot(*(xy[i] - xy[j]))) <= self.comm_range_m:
                    group[find(i)] = find(j)
        roots: dict[int, list[int]] = {}
        for i in range(k):
            roots.setdefault(find(i), []).append(i)
        touched: list[int] = []
        for members in roots.values():
            if len(members) < 2:
                continue
            merged = self.sims[members[0]].belief.copy()
            for m in members[1:]:
                merge_beliefs(merged, self.sims[m].belief, out=merged)
            for m in members:
                self.sims[m].belief[...] = merged
            touched += members
        return touched

    def _refresh_plans(self, windows: list[tuple[slice, slice]], full: list[int]) -> None:
        """Bring the planning maps up to date after a tick: copy the windows the tick's commands can
        have changed (and the whole map of a robot whose map was merged), then mark the teammates."""
        for i, sim in enumerate(self.sims):
            plan = self._plan[i]
            if i in full:
                plan[...] = sim.belief
                continue
            for w in windows:
                plan[w] = sim.belief[w]
        self._stamp_teammates()

    def _stamp_teammates(self) -> None:
        """Mark every robot's disc OCCUPIED in its teammates' planning maps (where a robot stood before it
        moved lies inside its command's window, which :meth:`_refresh_plans` has restored)."""
        h, w = self.gt.shape
        cells = []
        for sim in self.sims:
            rc = np.array(world_to_grid(sim.pose[0], sim.pose[1], self.resolution_m)) + self._disc
            ok = (rc[:, 0] >= 0) & (rc[:, 0] < h) & (rc[:, 1] >= 0) & (rc[:, 1] < w)
            cells.append(rc[ok])
        for i, plan in enumerate(self._plan):
            for j, rc in enumerate(cells):
                if j != i:
                    plan[rc[:, 0], rc[:, 1]] = OCCUPIED

    def __repr__(self) -> str:
        mode = "shared map" if self.shared else f"comm range {self.comm_range_m:g} m"
        return f"TeamSimulator({self.map_name!r}, {self.n_robots} robots, {mode}, ticks={self.ticks})"
