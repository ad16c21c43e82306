"""The full-knowledge oracle tour: a near-lower bound on the path an explorer needs for 95% explored.

An online explorer (greedy, cost, dgcnn, ...) discovers the map while it moves; the oracle is given the
whole ground truth in advance and plans a short tour from which the laser sees at least ``coverage``
(95%, the paper's episode goal, Sec. V-A/B) of the free space. Every explorer's path length divided by the
oracle's length for the same start (:func:`ratio_table`) is then a map-independent measure of how much
path it wastes: the fairest single number for comparing explorers across maps.

How the tour is built (:func:`oracle_tour`):

1. **Coverage units.** Exactly the environment's explored ratio (:meth:`Simulator.explored_ratio`): the
   cells counted are ``Simulator.explorable`` on the padded grid (by default the start's ground-truth free
   component, ``Simulator.reachable_free``; ``SimConfig.explorable = "observable"``: its cells a robot of
   this size can observe, :mod:`frontier4d.sim.visibility`). The start pose's own 360-degree rotation
   scan is free of path cost, as in the env; it is
   taken by a noise-free :class:`~frontier4d.sim.Simulator` reset at the start pose.
2. **Candidate viewpoints** are the C-space-free cells (``Simulator.cspace_free``) on a square lattice every
   ``spacing_m`` (rows and columns multiples of ``round(spacing_m / resolution)`` on the padded grid) that
   are reachable from the start cell through C-space-free cells.
3. **Visibility set** of a viewpoint (:func:`frontier4d.sim.visibility.visibility_sets`): the counted
   cells a noise-free 360-degree scan from the cell centre would mark ``FREE`` (one beam every
   ``laser_resolution_deg``, range ``laser_range_m``), traced by
   the simulator's own ray traversal :func:`frontier4d.sim.raycast.trace_ray` with the simulator's
   marking rule (a cell entered before the true range becomes known). The robot rotates in place at no
   path cost, so a viewpoint sees all around.
4. **Set cover**, two variants, and the shorter tour is the bound (both lengths are reported):

   * ``setcover``: greedy maximum-coverage-gain set cover (lazy evaluation; ties -> lowest candidate
     index) until the target is reached, then redundant viewpoints are pruned (latest chosen first), then
     an open-path TSP from the start: nearest neighbour + 2-opt + or-opt on geodesic distances.
   * ``costaware``: grows the tour itself: at every step the viewpoint with the largest
     ``coverage gain / (cheapest insertion cost into the current open path + spacing_m)`` is inserted
     where it is cheapest (exact lazy evaluation of the gains), until the target is reached; then the
     same pruning and 2-opt + or-opt.

   Geodesic distances are :func:`frontier4d.mapping.geodesic_distances` (the distances of
   :func:`~frontier4d.mapping.modified_dijkstra`, bit for bit, without parents) on the ground-truth C-space
   (walkable = ``cspace_free``; 8-connected, diagonal steps only when both orthogonal cells are free),
   one search per viewpoint used. Finally the tour is cut after the first viewpoint at which the target
   coverage is reached.

What the bound is and is not. The oracle tour is a feasible solution of a restricted problem (visit a
set of lattice viewpoints, stop and look around at each), and greedy set cover and 2-opt are heuristics,
so its length is an **upper bound on the true optimum** of that problem, not the optimum itself. It is
only a **near-lower bound** for online explorers, and an explorer can beat it (a ratio below 1 is
possible, not a bug), because: the explorers also see while they drive (the oracle counts nothing seen
between viewpoints); they may stop anywhere, not only on the lattice; the simulator drives any-angle
0.3 m steps while the oracle's distances are 8-connected grid paths (up to ~8% longer than straight
lines); and the explorers' laser has range noise (a long reading can mark a cell the noise-free scan
does not). It is also not a strict lower bound on the optimal *online* strategy in any formal sense: it
is a heuristic solution of an offline problem that is itself not a relaxation of the online one.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np

from frontier4d.config import SimConfig
from frontier4d.errors import ConfigError
from frontier4d.grid import FREE
from frontier4d.mapping import geodesic_distances
from frontier4d.sim import Simulator
from frontier4d.sim.visibility import visibility_sets

METHODS: tuple[str, ...] = ("setcover", "costaware")
DEFAULT_SPACING_M = 0.25
"""Default lattice spacing of the candidate viewpoints (4 cells at 16 px/m)."""


@dataclass(frozen=True)
class OracleTour:
    """A full-knowledge exploration tour from one start (module docstring).

    Attributes:
        length_m: geodesic length of the open tour start -> viewpoints (in ``order``), metres; the bound.
        viewpoints_xy: ``float64 [K, 2]`` viewpoint cell centres (x_m, y_m) in the map's (unpadded)
            metric frame, in the order the winning method selected them.
        order: ``int [K]`` the visiting order, indices into ``viewpoints_xy`` (the tour starts at the
            start pose, which is not listed).
        coverage: explored ratio after the start scan and the tour's scans (env units).
        wall_s: seconds this computation took.
        method: which variant gave ``length_m`` (``"setcover"`` or ``"costaware"``).
        lengths_m: tour length of every variant that was run.
        n_candidates: number of candidate viewpoints.
        start_coverage: explored ratio of the start scan alone.
        reached: whether ``coverage`` reached the requested target (False when the reachable candidate
            viewpoints cannot see enough: the tour then covers what they can).
    """

    length_m: float
    viewpoints_xy: np.ndarray
    order: np.ndarray
    coverage: float
    wall_s: float
    method: str = "setcover"
    lengths_m: dict[str, float] = field(default_factory=dict)
    n_candidates: int = 0
    start_coverage: float = 0.0
    reached: bool = True

    @property
    def tour_xy(self) -> np.ndarray:
        """The viewpoints in visiting order, ``[K, 2]``."""
        return self.viewpoints_xy[self.order]


# ------------------------------------------------------------------------------------------ set cover


@numba.njit(cache=True)
def _true_gain(indptr, ids, covered, j):  # pragma: no cover - numba
    g = 0
    for k in range(indptr[j], indptr[j + 1]):
        if not covered[ids[k]]:
            g += 1
    return g


@numba.njit(cache=True)
def _cover(indptr, ids, covered, j):  # pragma: no cover - numba
    n = 0
    for k in range(indptr[j], indptr[j + 1]):
        if not covered[ids[k]]:
            covered[ids[k]] = True
            n += 1
    return n


@numba.njit(cache=True)
def greedy_set_cover(indptr, ids, covered, target):  # pragma: no cover - numba
    """Lazy greedy maximum-gain set cover until ``covered.sum() >= target`` or no set adds anything.

    ``covered`` (bool, updated in place) holds what is already known. Returns the chosen set indices in
    selection order. Gains are upper bounds refreshed lazily (valid because coverage is submodular); the
    picked set always has the largest true gain."""
    n_sets = indptr.shape[0] - 1
    gains = np.empty(n_sets, np.int64)
    for j in range(n_sets):
        gains[j] = _true_gain(indptr, ids, covered, j)
    count = 0
    for i in range(covered.shape[0]):
        count += covered[i]
    chosen = np.empty(n_sets, np.int64)
    n_chosen = 0
    while count < target:
        j = int(np.argmax(gains)) if n_sets > 0 else -1
        if j < 0 or gains[j] <= 0:
            break
        g = _true_gain(indptr, ids, covered, j)
        if g != gains[j]:
            gains[j] = g
            continue
        count += _cover(indptr, ids, covered, j)
        gains[j] = 0
        chosen[n_chosen] = j
        n_chosen += 1
    return chosen[:n_chosen].copy()


def prune_redundant(
    indptr: np.ndarray, ids: np.ndarray, base_covered: np.ndarray, chosen: list[int], target: int
) -> list[int]:
    """Drop chosen sets (latest first) whose removal keeps the coverage at or above ``target``."""
    mult = base_covered.astype(np.int64) * (1 << 30)  # base cells can never be lost
    for j in chosen:
        np.add.at(mult, ids[indptr[j] : indptr[j + 1]], 1)
    covered = int((mult > 0).sum())
    keep = list(chosen)
    for j in reversed(list(chosen)):
        s = ids[indptr[j] : indptr[j + 1]]
        lost = int((mult[s] == 1).sum())
        if covered - lost >= target:
            mult[s] -= 1
            covered -= lost
            keep.remove(j)
    return keep


# ---------------------------------------------------------------------------------------------- tours


@numba.njit(cache=True)
def _path_len(d, order):  # pragma: no cover - numba
    s = 0.0
    for i in range(order.shape[0] - 1):
        s += d[order[i], order[i + 1]]
    return s


@numba.njit(cache=True)
def nearest_neighbour_path(d):  # pragma: no cover - numba
    """Open path from node 0 through every node of the distance matrix ``d``, nearest unvisited next
    (ties -> lowest index)."""
    n = d.shape[0]
    order = np.empty(n, np.int64)
    used = np.zeros(n, np.bool_)
    order[0] = 0
    used[0] = True
    for i in range(1, n):
        last = order[i - 1]
        best = -1
        bd = np.inf
        for j in range(n):
            if not used[j] and d[last, j] < bd:
                bd = d[last, j]
                best = j
        if best < 0:  # unreachable rest: append in index order
            for j in range(n):
                if not used[j]:
                    best = j
                    break
        order[i] = best
        used[best] = True
    return order


@numba.njit(cache=True)
def improve_open_path(d, order, max_rounds=1000):  # pragma: no cover - numba
    """2-opt + or-opt (segments of 1-3 moved, either direction) on an open path that starts at
    ``order[0]`` (fixed) and ends anywhere, until no improving move is left. ``d`` symmetric."""
    order = order.copy()
    n = order.shape[0]
    eps = 1e-9
    for _ in range(max_rounds):
        improved = False
        # 2-opt: reverse order[i..j]; edge (i-1, i) and (j, j+1) (none when j is the end)
        for i in range(1, n - 1):
            a = order[i - 1]
            b = order[i]
            for j in range(i + 1, n):
                c = order[j]
                if j == n - 1:
                    delta = d[a, c] - d[a, b]
                else:
                    e = order[j + 1]
                    delta = d[a, c] + d[b, e] - d[a, b] - d[c, e]
                if delta < -eps:
                    lo = i
                    hi = j
                    while lo < hi:
                        tmp = order[lo]
                        order[lo] = order[hi]
                        order[hi] = tmp
                        lo += 1
                        hi -= 1
                    improved = True
                    a = order[i - 1]
                    b = order[i]
        # or-opt: move segment order[i..i+L-1] between order[k] and order[k+1] (or to the end)
        for seg in range(1, 4):
            i = 1
            while i + seg - 1 < n:
                s0 = order[i]
                s1 = order[i + seg - 1]
                p = order[i - 1]
                has_next = i + seg < n
                nx = order[i + seg] if has_next else -1
                remove_gain = d[p, s0] + (d[s1, nx] - d[p, nx] if has_next else 0.0)
                best_delta = -eps
                best_k = -1
                best_rev = False
                for k in range(0, n):
                    if k >= i - 1 and k <= i + seg - 1:
                        continue
                    u = order[k]
                    if k + 1 < n:
                        w = order[k + 1]
                        add_f = d[u, s0] + d[s1, w] - d[u, w]
                        add_r = d[u, s1] + d[s0, w] - d[u, w]
                    else:
                        add_f = d[u, s0]
                        add_r = d[u, s1]
                    if add_f - remove_gain < best_delta:
                        best_delta = add_f - remove_gain
                        best_k = k
                        best_rev = False
                    if add_r - remove_gain < best_delta:
                        best_delta = add_r - remove_gain
                        best_k = k
                        best_rev = True
                if best_k >= 0:
                    segv = order[i : i + seg].copy()
                    if best_rev:
                        segv = segv[::-1].copy()
                    rest = np.concatenate((order[:i], order[i + seg :]))
                    kk = best_k if best_k < i else best_k - seg
                    order = np.concatenate((rest[: kk + 1], segv, rest[kk + 1 :]))
                    improved = True
                i += 1
        if not improved:
            break
    return order


def open_tsp(d: np.ndarray) -> tuple[np.ndarray, float]:
    """Open path from node 0 through all nodes of ``d`` (symmetric): nearest neighbour, then 2-opt +
    or-opt. Returns ``(order, length)``; ``order[0] == 0``."""
    d = np.ascontiguousarray(d, dtype=np.float64)
    if d.shape[0] <= 1:
        return np.zeros(d.shape[0], dtype=np.int64), 0.0
    order = improve_open_path(d, nearest_neighbour_path(d))
    return order, float(_path_len(d, order))


# ------------------------------------------------------------------------------------------ the oracle


@dataclass
class _Problem:
    """Everything the variants share for one (map, start)."""

    sim: Any
    res: float
    cand_cells: np.ndarray  # int [C, 2] padded
    indptr: np.ndarray
    ids: np.ndarray
    base: np.ndarray  # bool [n_ids] covered by the start scan
    n_ids: int
    target: int
    start_rc: tuple[int, int]
    start_dist_c: np.ndarray  # distances (m) from the start to each candidate
    rows: dict[int, np.ndarray] = field(default_factory=dict)  # candidate -> distances (m) to candidates

    def row(self, j: int) -> np.ndarray:
        """Geodesic distances (m) from candidate ``j`` to every candidate (cached Dijkstra)."""
        if j not in self.rows:
            r, c = (int(v) for v in self.cand_cells[j])
            dist = geodesic_distances(self.sim.cspace_free, (r, c))
            self.rows[j] = dist[self.cand_cells[:, 0], self.cand_cells[:, 1]] * self.res
        return self.rows[j]

    def matrix(self, chosen: list[int]) -> np.ndarray:
        """Distance matrix (m) over [start] + chosen."""
        n = len(chosen) + 1
        d = np.zeros((n, n))
        idx = np.asarray(chosen, dtype=np.int64)
        if n > 1:
            d[0, 1:] = self.start_dist_c[idx]
            d[1:, 0] = d[0, 1:]
            for a, j in enumerate(chosen):
                d[a + 1, 1:] = self.row(j)[idx]
        return np.minimum(d, d.T)  # numerical symmetry (the grid graph is undirected)

    def coverage_of(self, chosen: Iterable[int]) -> int:
        cov = self.base.copy()
        for j in chosen:
            cov[self.ids[self.indptr[j] : self.indptr[j + 1]]] = True
        return int(cov.sum())

    def cut_at_target(self, seq: list[int]) -> list[int]:
        """The shortest prefix of the visiting sequence reaching the target (all of it if none does)."""
        cov = self.base.copy()
        n = int(cov.sum())
        for i, j in enumerate(seq):
            s = self.ids[self.indptr[j] : self.indptr[j + 1]]
            n += int((~cov[s]).sum())
            cov[s] = True
            if n >= self.target:
                return seq[: i + 1]
        return list(seq)


def check_oracle_args(coverage: float, spacing_m: float, sim_config: SimConfig) -> None:
    if not isinstance(sim_config, SimConfig):
        raise ConfigError(f"sim_config must be a SimConfig, got {type(sim_config).__name__}")
    sim_config.validate()
    if not (isinstance(coverage, (int, float)) and 0.0 < float(coverage) <= 1.0):
        raise ConfigError(f"coverage must be in (0, 1], got {coverage!r}")
    if not (isinstance(spacing_m, (int, float)) and math.isfinite(spacing_m) and spacing_m > 0):
        raise ConfigError(f"spacing_m must be a positive number of metres, got {spacing_m!r}")


def _build_problem(
    occ_map: Any, start_pose: Any, sim_config: SimConfig, coverage: float, spacing_m: float
) -> _Problem:

    cfg = dataclasses.replace(sim_config, laser_noise_sigma_m=0.0, start_rotation_scan=True)
    sim = Simulator(occ_map, cfg, np.random.default_rng(0))
    sim.reset(start_pose=start_pose)
    res = sim.resolution_m
    reach = sim.explorable  # the env's explored-ratio cells (SimConfig.explorable)
    n_ids = int(reach.sum())
    reach_id = np.full(reach.shape, -1, dtype=np.int32)
    reach_id[reach] = np.arange(n_ids, dtype=np.int32)
    base = np.zeros(n_ids, dtype=bool)
    base[reach_id[reach & (sim.belief == FREE)]] = True
    start_rc = sim.robot_cell
    d0 = geodesic_distances(sim.cspace_free, start_rc)
    step = max(1, int(round(spacing_m / res)))
    lattice = np.zeros(reach.shape, dtype=bool)
    lattice[::step, ::step] = True
    cand = np.argwhere(lattice & sim.cspace_free & np.isfinite(d0))
    indptr, ids = visibility_sets(sim.gt, reach_id, cand, cfg, n_ids)
    target = int(math.ceil(float(coverage) * n_ids - 1e-9))
    return _Problem(
        sim=sim,
        res=res,
        cand_cells=cand,
        indptr=indptr,
        ids=ids,
        base=base,
        n_ids=n_ids,
        target=target,
        start_rc=start_rc,
        start_dist_c=d0[cand[:, 0], cand[:, 1]] * res if len(cand) else np.zeros(0),
    )


def _finish_tour(p: _Problem, chosen: list[int]) -> tuple[list[int], list[int], float]:
    """Prune, order (2-opt + or-opt, starting from the given sequence and from nearest neighbour; the
    shorter wins), cut at the target. Returns (kept candidate ids in selection order, visiting sequence,
    length m)."""
    chosen = prune_redundant(p.indptr, p.ids, p.base, chosen, p.target)
    if not chosen:
        return [], [], 0.0
    d = p.matrix(chosen)
    seq_order = improve_open_path(d, np.arange(len(chosen) + 1, dtype=np.int64))
    nn_order, nn_len = open_tsp(d)
    order = seq_order if _path_len(d, seq_order) <= nn_len else nn_order
    seq = p.cut_at_target([chosen[i - 1] for i in order[1:]])
    idx = [0] + [chosen.index(j) + 1 for j in seq]
    kept = [j for j in chosen if j in set(seq)]
    return kept, seq, float(sum(d[idx[i], idx[i + 1]] for i in range(len(idx) - 1)))


def _setcover(p: _Problem) -> list[int]:
    covered = p.base.copy()
    return [int(j) for j in greedy_set_cover(p.indptr, p.ids, covered, p.target)]


def _costaware(p: _Problem, spacing_m: float) -> list[int]:
    """Grow an open path by the best coverage-gain / insertion-cost ratio (exact lazy gains)."""
    n_c = len(p.cand_cells)
    covered = p.base.copy()
    count = int(covered.sum())
    gains = np.array([_true_gain(p.indptr, p.ids, covered, j) for j in range(n_c)], dtype=np.float64)
    path: list[int] = []  # candidate ids in path order (the start is before them)
    rows = [p.start_dist_c]
    while count < p.target:
        live = gains > 0
        if not live.any():
            break
        # cheapest insertion of each candidate: after the last node, or between consecutive nodes
        # rows[k]: distances of path node k (the start first) to every candidate
        cost = rows[-1].copy()
        pos = np.full(n_c, len(rows) - 1)
        for k in range(len(rows) - 1):
            edge = rows[k][path[k]]  # d(node k, node k+1); node k+1 is candidate path[k]
            c = rows[k] + rows[k + 1] - edge
            better = c < cost
            cost[better] = c[better]
            pos[better] = k
        cost = np.maximum(cost, 0.0)
        while True:
            score = np.where(live, gains / (cost + spacing_m), -1.0)
            j = int(np.argmax(score))
            if score[j] <= 0:
                break
            g = _true_gain(p.indptr, p.ids, covered, j)
            if g == gains[j]:
                break
            gains[j] = g
            live[j] = g > 0
        if score[j] <= 0:
            break
        count += _cover(p.indptr, p.ids, covered, j)
        gains[j] = 0
        k = int(pos[j])
        path.insert(k, j)
        rows.insert(k + 1, p.row(j))
    return path


def oracle_tour(
    occ_map: Any,
    start_pose: Any,
    sim_config: SimConfig = SimConfig(),  # noqa: B008
    coverage: float = 0.95,
    spacing_m: float = DEFAULT_SPACING_M,
    methods: Iterable[str] = METHODS,
) -> OracleTour:
    """The full-knowledge tour from ``start_pose`` that lets the laser see ``coverage`` of the free space.

    Args:
        occ_map: the ground-truth :class:`~frontier4d.maps.OccupancyMap` (simulator resolution).
        start_pose: ``(x_m, y_m, theta_rad)`` in the map's metric frame (as ``Simulator.reset`` takes).
        sim_config: laser range / angular resolution, robot radius, padding (noise is ignored).
        coverage: target explored ratio in env units (paper: 0.95).
        spacing_m: lattice spacing of the candidate viewpoints.
        methods: variants to run (``"setcover"``, ``"costaware"``); the shortest tour is returned.

    Raises:
        PoseError: the start pose is outside the map or in collision. ConfigError: bad arguments.
    """
    t0 = time.perf_counter()
    check_oracle_args(coverage, spacing_m, sim_config)
    methods = list(methods)
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise ConfigError(f"unknown oracle method(s) {bad or methods}; choose from {', '.join(METHODS)}")
    p = _build_problem(occ_map, start_pose, sim_config, coverage, spacing_m)
    results: dict[str, tuple[list[int], list[int], float]] = {}
    for m in methods:
        chosen = _setcover(p) if m == "setcover" else _costaware(p, float(spacing_m))
        results[m] = _finish_tour(p, chosen)
    best = min(methods, key=lambda m: (results[m][2], methods.index(m)))
    kept, seq, length = results[best]
    covered = p.coverage_of(seq)
    sim = p.sim
    if kept:
        cells = p.cand_cells[np.asarray(kept)]
        x = (cells[:, 1] + 0.5) * p.res
        y = (cells[:, 0] + 0.5) * p.res
        mx, my = sim.sim_to_map(x, y)
        xy = np.stack([mx, my], axis=1)
    else:
        xy = np.zeros((0, 2))
    return OracleTour(
        length_m=float(length),
        viewpoints_xy=xy,
        order=np.array([kept.index(j) for j in seq], dtype=np.int64),
        coverage=covered / p.n_ids,
        wall_s=time.perf_counter() - t0,
        method=best,
        lengths_m={m: float(results[m][2]) for m in methods},
        n_candidates=int(len(p.cand_cells)),
        start_coverage=float(p.base.sum()) / p.n_ids,
        reached=covered >= p.target,
    )
