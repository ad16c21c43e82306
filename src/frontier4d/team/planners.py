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
import math
from typing import Any

import numba
import numpy as np

from frontier4d.config import check_field_types
from frontier4d.errors import ConfigError, PoseError
from frontier4d.mapping import distances_between, nearest_walkable
from frontier4d.planning.deadends import dead_end_groups
from frontier4d.planning.tours import TourConfig, choose_tour_row, held_karp_tables, row_costs, tour_stops
from frontier4d.policies import make_policy
from frontier4d.policies.classic import frontier_rows
from frontier4d.policies.tour import STOUR_CONFIG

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

    def validate(self) -> TeamTourConfig:
        check_field_types(self)
        self.tour.validate()
        return self


class TeamTourPolicy:
    """``stour`` for K robots: the stops split so the longest robot tour is shortest (module docstring)."""

    name = "team_tour"

    def __init__(self, k: int | None = None, config: TeamTourConfig | None = None) -> None:
        cfg = config or TeamTourConfig()
        if k is not None:
            cfg = dataclasses.replace(cfg, tour=dataclasses.replace(cfg.tour, k=k))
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
        reps = tour_stops(state, cfg, closed=closed, prev_goal=prev)
        if len(reps) == 1:
            return int(reps[0])
        res = state.resolution_m
        stops = state.cells[reps] - state.origin
        starts, offsets, whose = self._mate_starts(state, u.robot_cells(), u.team_goals(), mates)
        # one early-stopped search per stop and per teammate start: stop-to-stop and teammate-to-stop
        d = distances_between(state.walkable_window, np.concatenate([stops, starts]).astype(np.int64))
        d = np.minimum(d, d.T) * res
        n = len(reps)
        dd = np.ascontiguousarray(d[:n, :n])
        d0 = [row_costs(state, cfg, prev)[reps]]
        for j in mates:
            i = whose.get(j)
            d0.append(np.full(n, np.inf) if i is None else offsets[i] + d[n + i, :n])
        hk = np.stack([subset_costs(d, dd)[0] for d in d0])
        longest, mine = minmax_split(hk)
        self.last_split = (float(longest), int(mine))
        _, lead = subset_costs(d0[0], dd)
        return int(reps[lead[mine]])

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


TEAM_POLICIES: dict[str, type] = {"coord_greedy": CoordinatedGreedyPolicy, "team_tour": TeamTourPolicy}
"""The team planners; any other name is a single-robot policy run by every robot on its own."""


def make_team_policy(name: str, **kwargs: Any) -> Any:
    """A team planner of :data:`TEAM_POLICIES`, else the single-robot policy ``name`` (uncoordinated)."""
    if name in TEAM_POLICIES:
        try:
            return TEAM_POLICIES[name](**kwargs)
        except TypeError as exc:
            raise ConfigError(f"policy {name}: {exc}") from None
    return make_policy(name, **kwargs)


__all__ = [
    "CoordinatedGreedyPolicy",
    "TEAM_POLICIES",
    "TeamTourConfig",
    "TeamTourPolicy",
    "make_team_policy",
    "minmax_split",
    "subset_costs",
]
