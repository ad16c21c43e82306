"""The ``tour`` baseline: go to the first frontier group of a shortest open tour through the nearest groups.

Nearest-frontier greedy (Yamauchi 1997) never looks past its next goal, so it leaves pockets behind and
comes back for them. Planners such as FUEL (Zhou et al. 2021) and TARE (Cao et al. 2021) instead order
the frontiers by a travelling-salesman tour and follow its first leg. This is that idea on our state:

* The frontier groups of the state (8-connected components of frontier cells) are the tour's stops.
  Groups of fewer than ``min_cells`` cells are dropped while a bigger one exists (the episode stops at
  95% explored, so slivers behind furniture rarely matter; they are still visited when nothing else is
  left).
* The ``k`` stops nearest the robot (geodesic distance) are kept. Each is represented by its
  nearest frontier cell, the cell greedy would drive to.
* Geodesic distances between the stops come from one Dijkstra pass per stop on the walkable map (the
  same C-space graph as the state), each stopped once all stops are closed
  (:func:`~frontier4d.mapping.dijkstra.distances_between`); the distance from the robot comes from the
  state itself.
* The shortest open path robot -> every stop (any end) is solved exactly with Held-Karp dynamic
  programming (``O(2^k k^2)``; ``k = 10`` takes about a millisecond).
* The action is the frontier row of the tour's first stop. With ``discount < 1`` the tour's tail (the
  legs after the first stop, which the frontiers found on the way will change) counts less: stop ``i``
  costs ``d0[i] + discount * tail[i]``, so ``discount = 0`` is greedy over the kept groups.

It reads only the belief map of the bound environment (like the cost method), never the true map. It is
also the teacher that the shipped dgcnn policy imitates (:mod:`frontier4d.agents.imitate`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from frontier4d.agents.base import register_policy
from frontier4d.agents.classic import frontier_rows
from frontier4d.errors import ConfigError
from frontier4d.mapping.dijkstra import distances_between

MAX_STOPS = 14
"""Upper bound on ``TourConfig.k``: Held-Karp needs 2^k * k memory cells."""


@numba.njit(cache=True)
def _held_karp(start: np.ndarray, dd: np.ndarray):  # pragma: no cover - numba
    """Held-Karp tables over open paths through stop subsets: ``cost[set, end]`` (the shortest path that
    begins at some stop ``i`` with cost ``start[i]``, covers ``set`` and ends at ``end``) and
    ``first[set, end]``, that path's first stop."""
    k = start.shape[0]
    full = 1 << k
    cost = np.full((full, k), np.inf)
    first = np.full((full, k), -1, dtype=np.int64)
    for i in range(k):
        cost[1 << i, i] = start[i]
        first[1 << i, i] = i
    for s in range(1, full):
        for j in range(k):
            c = cost[s, j]
            if c == np.inf:
                continue
            for n in range(k):
                if s & (1 << n):
                    continue
                t = s | (1 << n)
                nc = c + dd[j, n]
                if nc < cost[t, n]:
                    cost[t, n] = nc
                    first[t, n] = first[s, j]
    return cost, first


@numba.njit(cache=True)
def open_tour_first(d0: np.ndarray, dd: np.ndarray) -> tuple[int, float]:  # pragma: no cover - numba
    """Exact shortest open path from the robot through all ``K`` stops (Held-Karp).

    ``d0[i]`` is the distance robot -> stop i, ``dd[i, j]`` stop i -> stop j. Returns (the first stop of
    an optimal path, its length); ties go to the lower index.
    """
    cost, first = _held_karp(d0, dd)
    full = cost.shape[0]
    best = np.inf
    bi = 0
    for j in range(d0.shape[0]):
        if cost[full - 1, j] < best:
            best = cost[full - 1, j]
            bi = first[full - 1, j]
    return bi, best


@numba.njit(cache=True)
def open_tour_costs(d0: np.ndarray, dd: np.ndarray) -> np.ndarray:  # pragma: no cover - numba
    """For every stop ``i``, the length of the shortest open path robot -> ``i`` first -> every other stop.

    ``dd`` must be symmetric: a shortest path that starts at ``i`` and covers a set is the reverse of one
    that ends at ``i``, so one Held-Karp table over paths with a free start (start cost 0) gives all of
    them: ``cost_i = d0[i] + h[all, i]``. Its minimum is :func:`open_tour_first`'s length.
    """
    h, _ = _held_karp(np.zeros(d0.shape[0]), dd)
    return d0 + h[h.shape[0] - 1]


@dataclass(frozen=True)
class TourConfig:
    k: int = 10
    """Stops of the tour: the k nearest frontier groups (after the size filter)."""
    min_cells: int = 8
    """Groups with fewer frontier cells are skipped while a bigger group exists."""
    discount: float = 1.0
    """Weight of the tour's tail: stop ``i`` costs ``d0[i] + discount * (shortest open path from i
    through the other stops)``. 1 is the shortest tour; 0 is the nearest stop (greedy over the kept
    groups); in between, the far legs of the tour, which new frontiers will change, count less."""

    def validate(self) -> TourConfig:
        if not 1 <= self.k <= MAX_STOPS:
            raise ConfigError(f"tour k must be in 1..{MAX_STOPS}, got {self.k}")
        if self.min_cells < 0:
            raise ConfigError(f"tour min_cells must be >= 0, got {self.min_cells}")
        if not 0.0 <= self.discount <= 1.0:
            raise ConfigError(f"tour discount must be in [0, 1], got {self.discount}")
        return self


def tour_stops(state: Any, config: TourConfig) -> np.ndarray:
    """Frontier rows of the tour's stops (each group's nearest row), nearest first."""
    nf = state.n_frontier
    groups_of_row = state.frontier_group_of_point[:nf]
    # rows are sorted by distance, so the first row of each group is its nearest one
    groups, first_row = np.unique(groups_of_row, return_index=True)
    sizes = np.bincount(state.frontier_groups, minlength=int(groups.max()) + 1)[groups]
    keep = sizes >= config.min_cells
    if not keep.any():
        keep[:] = True
    reps = first_row[keep]
    reps = reps[np.argsort(state.points[reps, 3], kind="stable")]
    return reps[: config.k]


def _stop_distances(state: Any, config: TourConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(the stops' frontier rows, robot -> stop metres ``d0``, stop -> stop metres ``dd``; ``dd`` is None
    for a single stop)."""
    reps = tour_stops(state, config)
    d0 = state.points[reps, 3].astype(np.float64)
    if len(reps) == 1:
        return reps, d0, None
    dd = distances_between(state.walkable, state.cells[reps])
    return reps, d0, np.minimum(dd, dd.T) * state.resolution_m


def choose_tour_row(state: Any, config: TourConfig) -> int:
    """The frontier row the tour policy drives to on a :class:`~frontier4d.mapping.FrontierState`."""
    reps, d0, dd = _stop_distances(state, config)
    if dd is None:
        return int(reps[0])
    if config.discount == 1.0:
        first, _ = open_tour_first(d0, dd)
    else:
        tail = open_tour_costs(d0, dd) - d0
        first = int(np.argmin(d0 + config.discount * tail))
    return int(reps[first])


def tour_first_costs(state: Any, config: TourConfig) -> tuple[np.ndarray, np.ndarray]:
    """(the stops' frontier rows, for each the length in metres of the shortest open tour that visits it
    first, its tail weighted by ``config.discount``): the tour's view of every candidate it considers,
    for soft imitation labels. Its argmin is :func:`choose_tour_row`'s stop."""
    reps, d0, dd = _stop_distances(state, config)
    if dd is None:
        return reps, d0
    return reps, d0 + config.discount * (open_tour_costs(d0, dd) - d0)


@register_policy("tour")
class TourPolicy:
    """Follow the first leg of the shortest open tour through the nearest frontier groups (see module)."""

    name = "tour"

    def __init__(
        self,
        k: int | None = None,
        min_cells: int | None = None,
        discount: float | None = None,
        config: TourConfig | None = None,
    ):
        given = {"k": (k, int), "min_cells": (min_cells, int), "discount": (discount, float)}
        cfg = dataclasses.replace(
            config or TourConfig(), **{n: cast(v) for n, (v, cast) in given.items() if v is not None}
        )
        self.config = cfg.validate()
        self._env = None

    def reset(self, env: Any = None, seed: int | None = None) -> None:
        self._env = env

    def act(self, obs: dict[str, np.ndarray]) -> int:
        if self._env is None:
            raise ConfigError("the tour policy needs reset(env) before act(): it reads the walkable map")
        frontier_rows(obs)  # a clear error when there is nothing to choose
        return choose_tour_row(self._env.unwrapped.state, self.config)
