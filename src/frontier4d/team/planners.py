"""Team planners (issue 29, build item 3): policies for :class:`~frontier4d.team.env.TeamExploreEnv` that
read only the deciding robot's belief map, the team's positions and the goals the other robots are driving
to.

* **Uncoordinated**: any single-robot policy (``greedy``, ``stour``, ...; :func:`make_team_policy` makes
  it with :func:`frontier4d.policies.make_policy`). The team env presents the deciding robot as the single
  robot's env (``env.unwrapped.sim``, ``.state``, ``.last_goal_rc``), so each robot runs the policy on
  its own, blind to where its teammates are heading (``greedy``: each to its nearest frontier).
* ``coord_greedy`` (:class:`CoordinatedGreedyPolicy`): Burgard et al. 2005 (Coordinated multi-robot
  exploration, IEEE T-RO 21(3)): the utility of a frontier target falls with its distance to the targets
  already assigned to the other robots, ``P(d) = max(0, 1 - d / radius_m)`` (radius = the laser range:
  what a robot at the assigned goal will see), and the robot takes the target of least
  ``path distance + discount_m * sum_j P(|target - goal_j|)`` (``discount_m`` = 1 / beta, in metres of
  path a fully overlapped target costs).
* ``team_tour`` (:class:`TeamTourPolicy`): ``stour`` carried to K robots. The stops are ``stour``'s (the
  deciding robot's ``k`` nearest 2 m pieces of the frontier groups the dead-end rules keep, its
  commitment to its previous goal); a teammate's cost to each stop is its geodesic distance from its
  current goal plus its straight-line distance to that goal (from its position if it has no goal), from
  one early-stopped search per stop and per teammate (``distances_between``, which gives the stop-to-stop
  distances too); then the stops are split among the robots so that the longest open tour is shortest
  (exact: Held-Karp tables per robot, then a dynamic programme over subsets, O(K 3^k); ties go to the
  smaller total), the deciding robot taking at least one stop, and the deciding robot drives to the
  first stop of its own tour. A team of one is ``stour``.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from typing import Any

import numba
import numpy as np

from frontier4d.config import check_field_types
from frontier4d.errors import ConfigError, PoseError
from frontier4d.mapping import distances_between, nearest_walkable
from frontier4d.planning.deadends import dead_end_groups
from frontier4d.planning.tours import (
    TourConfig,
    choose_tour_row,
    held_karp_tables,
    row_costs,
    tour_stops,
)
from frontier4d.policies import make_policy
from frontier4d.policies.classic import frontier_rows
from frontier4d.policies.tour import STOUR_CONFIG
from frontier4d.team.env import WAIT

TEAM_START_SEARCH_CELLS = 10
"""How far (cells) a teammate's Dijkstra may move its start to a walkable cell (its own disc is marked
occupied in the deciding robot's cloud)."""


def _bound_env(policy: Any) -> Any:
    if policy._env is None:
        raise ConfigError(f"the {policy.name} policy needs reset(env) with a TeamExploreEnv before act()")
    return policy._env.unwrapped


class CoordinatedGreedyPolicy:
    """Nearest frontier, discounted around the goals of the other robots (Burgard et al. 2005; module
    docstring). ``discount_m``: metres of path a target inside an assigned goal's view costs;
    ``radius_m``: the radius of that view (the laser range)."""

    name = "coord_greedy"

    def __init__(self, discount_m: float = 4.0, radius_m: float = 2.0) -> None:
        for n, v in (("discount_m", discount_m), ("radius_m", radius_m)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ConfigError(f"coord_greedy {n} must be a finite number >= 0, got {v!r}")
        if radius_m == 0:
            raise ConfigError("coord_greedy radius_m must be > 0")
        self.discount_m = float(discount_m)
        self.radius_m = float(radius_m)
        self._env = None

    def reset(self, env: Any = None, seed: int | None = None) -> None:
        self._env = env

    def act(self, obs: dict[str, np.ndarray]) -> int:
        u = _bound_env(self)
        frontier_rows(obs)
        state = u.state
        nf = int(state.n_frontier)
        cost = state.points[:nf, 3].astype(np.float64)
        cells = state.cells[:nf].astype(np.float64)
        for j, goal in enumerate(u.team_goals()):
            if j == u.current_robot or goal is None:
                continue
            d = np.hypot(*(cells - np.asarray(goal, dtype=np.float64)).T) * state.resolution_m
            cost += self.discount_m * np.maximum(0.0, 1.0 - d / self.radius_m)
        return int(np.argmin(cost))


@numba.njit(cache=True)
def minmax_split(hk: np.ndarray) -> tuple[float, int]:  # pragma: no cover - numba
    """Split all stops among ``K`` robots so the longest robot tour is shortest (ties: the smaller sum).

    ``hk[r, s]`` is robot ``r``'s cost of covering the stop subset ``s`` (bit mask; ``hk[r, 0] = 0``).
    Robot 0 takes at least one stop. Returns (the longest tour, robot 0's subset)."""
    k, full = hk.shape
    every = full - 1
    # fmax / fsum[r, mask]: the best (longest tour, total) of robots r .. k-1 covering the stops of mask
    fmax = np.full((k + 1, full), np.inf)
    fsum = np.full((k + 1, full), np.inf)
    fmax[k, 0] = 0.0
    fsum[k, 0] = 0.0
    for r in range(k - 1, 0, -1):
        for mask in range(full):
            sub = mask
            while True:
                rest = mask ^ sub
                m = max(hk[r, sub], fmax[r + 1, rest])
                t = hk[r, sub] + fsum[r + 1, rest]
                if m < fmax[r, mask] - 1e-9 or (m <= fmax[r, mask] + 1e-9 and t < fsum[r, mask] - 1e-9):
                    fmax[r, mask] = m
                    fsum[r, mask] = t
                if sub == 0:
                    break
                sub = (sub - 1) & mask
    best_m, best_t, best_sub = np.inf, np.inf, every
    sub = every
    while sub != 0:  # robot 0 takes at least one stop
        rest = every ^ sub
        m = max(hk[0, sub], fmax[1, rest])
        t = hk[0, sub] + fsum[1, rest]
        if m < best_m - 1e-9 or (m <= best_m + 1e-9 and t < best_t - 1e-9):
            best_m, best_t, best_sub = m, t, sub
        sub = (sub - 1) & every
    return best_m, best_sub


def subset_costs(d0: np.ndarray, dd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(``float64 [2^S]`` the shortest open path from the robot through each stop subset, any end;
    ``int64 [2^S]`` that path's first stop), from the robot's costs ``d0 [S]`` to the stops and the
    stop distances ``dd [S, S]`` (Held-Karp tables). The empty subset costs 0 (first stop -1)."""
    cost, first = held_karp_tables(np.ascontiguousarray(d0, dtype=np.float64), dd)
    end = np.argmin(cost, axis=1)
    rows = np.arange(cost.shape[0])
    out = cost[rows, end]
    out[0] = 0.0
    lead = first[rows, end]
    lead[0] = -1
    return out, lead


@dataclasses.dataclass(frozen=True)
class TeamTourConfig:
    """The ``team_tour`` planner: ``stour``'s stops and filters, split among the robots."""

    tour: TourConfig = STOUR_CONFIG
    """The single robot's tour settings (the stops: ``k``, size and dead-end filters, pieces, commitment)."""
    yield_m: float | None = None
    """The deciding robot waits (:data:`~frontier4d.team.env.WAIT`) when, for every stop, a teammate
    with a running decision has a tour start (its goal, with its way there) this many metres nearer
    than the deciding robot is; None: it always drives (the makespan is the longest path, and a robot
    that would only follow its teammates adds to it)."""

    def validate(self) -> TeamTourConfig:
        check_field_types(self)
        self.tour.validate()
        y = self.yield_m
        if y is not None and not (math.isfinite(y) and y >= 0):
            raise ConfigError(f"team_tour yield_m must be a finite number of metres >= 0 or None, got {y!r}")
        return self


REMOVED_TEAM_TOUR_OPTIONS = (
    "path_offsets",
    "yield_split",
    "yield_far",
    "lead_discount",
    "mates_from_positions",
    "voronoi",
    "mate_fields",
)
"""``team_tour`` / ``yield_tour`` options that were removed: none measured better than the planners as
they are (``docs/history.md``, "Team tour options"); naming one is a ConfigError that says so."""


class TeamTourPolicy:
    """``stour`` for K robots: the stops split so the longest robot tour is shortest (module docstring)."""

    name = "team_tour"

    default_config = TeamTourConfig()

    def __init__(
        self,
        k: int | None = None,
        split_m: float | None = None,
        yield_m: float | None = None,
        config: TeamTourConfig | None = None,
    ) -> None:
        cfg = config or self.default_config
        tour = {n: v for n, v in (("k", k), ("split_m", split_m)) if v is not None}
        if tour:
            cfg = dataclasses.replace(cfg, tour=dataclasses.replace(cfg.tour, **tour))
        if yield_m is not None:
            cfg = dataclasses.replace(cfg, yield_m=yield_m)
        self.config = cfg.validate()
        self._env = None
        self.last_split: tuple[float, int] | None = None

    def reset(self, env: Any = None, seed: int | None = None) -> None:
        self._env = env

    def act(self, obs: dict[str, np.ndarray]) -> int:
        u = _bound_env(self)
        frontier_rows(obs)
        cfg = self.config.tour
        state = u.state
        closed = dead_end_groups(u.sim.belief, state, cfg) if cfg.filters_dead_ends else None
        prev = u.last_goal_rc if cfg.commit_m > 0.0 else None
        me = u.current_robot
        mates = [j for j in range(u.n_robots) if j != me]
        if not mates:
            return choose_tour_row(state, cfg, closed=closed, prev_goal=prev)
        starts, offsets, whose = self._mate_starts(state, u.robot_cells(), u.team_goals(), mates)
        reps = tour_stops(state, cfg, closed=closed, prev_goal=prev)
        may_yield = self.config.yield_m is not None and self._may_yield(u, mates, state, reps, prev)
        if len(reps) == 1 and not may_yield:
            return int(reps[0])
        dd, d0 = self._costs(state, reps, starts, offsets, whose, mates, prev)
        if may_yield and self._yields(u, mates, d0):
            return WAIT
        hk = np.stack([subset_costs(d, dd)[0] for d in d0])
        longest, mine = minmax_split(hk)
        self.last_split = (float(longest), int(mine))
        _, lead = subset_costs(d0[0], dd)
        return int(reps[lead[mine]])

    def _costs(
        self,
        state: Any,
        reps: np.ndarray,
        starts: np.ndarray,
        offsets: list[float],
        whose: dict[int, int],
        mates: list[int],
        prev: Any,
    ) -> tuple[np.ndarray, list[np.ndarray]]:
        """(stop-to-stop metres ``[S, S]``, every robot's cost to each stop, the deciding robot first
        (:func:`~frontier4d.planning.tours.row_costs`), then the teammates' (inf without a start)), from
        one early-stopped search per stop and per teammate start."""
        stops = state.cells[reps] - state.origin
        n = len(reps)
        d = distances_between(state.walkable_window, np.concatenate([stops, starts]).astype(np.int64))
        d = np.minimum(d, d.T) * state.resolution_m
        dd = np.ascontiguousarray(d[:n, :n])
        d0 = [row_costs(state, self.config.tour, prev)[reps]]
        for j in mates:
            i = whose.get(j)
            d0.append(np.full(n, np.inf) if i is None else offsets[i] + d[n + i, :n])
        return dd, d0

    def _may_yield(self, u: Any, mates: list[int], state: Any, reps: np.ndarray, prev: Any) -> bool:
        """Whether :meth:`_yields` can hold before any teammate distance is known: a teammate is busy,
        and no stop costs the deciding robot ``yield_m`` or less (a teammate's cost is >= 0)."""
        goals = u.team_goals()
        if not any(goals[j] is not None for j in mates):
            return False
        return bool((row_costs(state, self.config.tour, prev)[reps] > self.config.yield_m).all())

    def _yields(self, u: Any, mates: list[int], d0: list[np.ndarray]) -> bool:
        """``TeamTourConfig.yield_m``: whether every stop is ``yield_m`` metres cheaper for a teammate
        on its way (with a running decision) than for the deciding robot, and the robot has not stood in
        a teammate's way while it waited (``TeamExploreEnv.in_the_way``)."""
        if u.in_the_way(u.current_robot):
            return False
        goals = u.team_goals()
        busy = [d0[i + 1] for i, j in enumerate(mates) if goals[j] is not None]
        return bool(busy) and bool((np.min(busy, axis=0) + self.config.yield_m < d0[0]).all())

    @staticmethod
    def _mate_starts(
        state: Any, cells: list, goals: list, mates: list[int]
    ) -> tuple[np.ndarray, list[float], dict[int, int]]:
        """Where each teammate's tour starts, as walkable cells of the state's window (``int [M, 2]``):
        its goal (its straight-line way there, m, is its offset), else its position (offset 0), moved to
        the nearest walkable cell; ``whose`` maps a teammate to its row (a teammate with no walkable
        start nearby has none: its costs are inf)."""
        r0, r1, c0, c1 = state.window
        res = state.resolution_m
        rows, offsets, whose = [], [], {}
        for j in mates:
            goal, cell = goals[j], cells[j]
            start = goal if goal is not None else cell
            local = (int(start[0]) - r0, int(start[1]) - c0)
            if not (0 <= local[0] < r1 - r0 and 0 <= local[1] < c1 - c0):
                continue
            try:
                local = nearest_walkable(state.walkable_window, local, TEAM_START_SEARCH_CELLS)
            except PoseError:
                continue
            whose[j] = len(rows)
            rows.append(local)
            offsets.append(0.0 if goal is None else math.hypot(goal[0] - cell[0], goal[1] - cell[1]) * res)
        return np.asarray(rows, dtype=np.int64).reshape(-1, 2), offsets, whose


YIELD_TOUR_CONFIG = TeamTourConfig(yield_m=1.0)
"""The ``yield_tour`` planner: ``team_tour`` whose robots wait when teammates on their way reach every
stop at least 1 m sooner (``TeamTourConfig.yield_m``)."""


class YieldTourPolicy(TeamTourPolicy):
    """``team_tour`` with :data:`YIELD_TOUR_CONFIG`: a robot that would only follow its teammates waits."""

    name = "yield_tour"
    default_config = YIELD_TOUR_CONFIG


TEAM_POLICIES: dict[str, type] = {
    "coord_greedy": CoordinatedGreedyPolicy,
    "team_tour": TeamTourPolicy,
    "yield_tour": YieldTourPolicy,
}
"""The team planners; any other name is a single-robot policy run by every robot on its own."""

LEARNED_TEAM_POLICIES: dict[str, tuple[str, str]] = {
    "team_dgcnn": ("frontier4d.team.learned", "make_team_dgcnn"),
}
"""The learned team policies, as (module, factory): imported when one is made (they need torch)."""


def team_policy_factory(name: str) -> Any:
    """The factory of the team policy ``name`` (:data:`TEAM_POLICIES`, :data:`LEARNED_TEAM_POLICIES`);
    None for a single-robot policy's name."""
    if name in TEAM_POLICIES:
        return TEAM_POLICIES[name]
    if name in LEARNED_TEAM_POLICIES:
        module, factory = LEARNED_TEAM_POLICIES[name]
        return getattr(importlib.import_module(module), factory)
    return None


def make_team_policy(name: str, **kwargs: Any) -> Any:
    """A team policy (:func:`team_policy_factory`), else the single-robot policy ``name``
    (uncoordinated)."""
    factory = team_policy_factory(name)
    if isinstance(factory, type) and issubclass(factory, TeamTourPolicy):
        for key in REMOVED_TEAM_TOUR_OPTIONS:
            if key in kwargs:
                raise ConfigError(
                    f"policy {name}: the option {key!r} was removed (it measured no better than the "
                    "planner without it; docs/history.md, 'Team tour options')"
                )
    if factory is not None:
        try:
            return factory(**kwargs)
        except TypeError as exc:
            raise ConfigError(f"policy {name}: {exc}") from None
    return make_policy(name, **kwargs)


__all__ = [
    "CoordinatedGreedyPolicy",
    "LEARNED_TEAM_POLICIES",
    "REMOVED_TEAM_TOUR_OPTIONS",
    "TEAM_POLICIES",
    "TeamTourConfig",
    "TeamTourPolicy",
    "YIELD_TOUR_CONFIG",
    "YieldTourPolicy",
    "make_team_policy",
    "minmax_split",
    "team_policy_factory",
    "subset_costs",
]
