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
   this size can observe, :mod:`frontier4d.mapping.visibility`). The start pose's own 360-degree rotation
   scan is free of path cost, as in the env; it is
   taken by a noise-free :class:`~frontier4d.sim.Simulator` reset at the start pose.
2. **Candidate viewpoints** are the C-space-free cells (``Simulator.cspace_free``) on a square lattice every
   ``spacing_m`` (rows and columns multiples of ``round(spacing_m / resolution)`` on the padded grid) that
   are reachable from the start cell through C-space-free cells.
3. **Visibility set** of a viewpoint (:func:`frontier4d.mapping.visibility.visibility_sets`): the counted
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

import argparse
import csv
import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numba
import numpy as np

from frontier4d import interrupt
from frontier4d.config import MAX_TRIALS, EnvConfig, SimConfig, check_int, override, to_dict
from frontier4d.errors import ConfigError
from frontier4d.eval.records import (
    EPISODES_CSV,
    RUN_JSON,
    EvaluationError,
    csv_cell,
    existing_folder,
    markdown_table,
    outcome_row_ok,
    output_folder,
    read_episodes,
    read_run_record,
    read_stream_csv,
)
from frontier4d.eval.starts import check_starts, normalise_starts, starts_record, trials_and_starts
from frontier4d.grid import FREE
from frontier4d.mapping.visibility import visibility_sets

METHODS: tuple[str, ...] = ("setcover", "costaware")
ORACLE_CSV = "oracle.csv"
ORACLE_JSON = "oracle.json"
RATIO_CSV = "oracle_ratio.csv"
RATIO_MD = "oracle_ratio.md"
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
            from frontier4d.mapping import geodesic_distances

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


def _check_args(coverage: float, spacing_m: float, sim_config: SimConfig) -> None:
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
    from frontier4d.mapping import geodesic_distances
    from frontier4d.sim import Simulator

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
    _check_args(coverage, spacing_m, sim_config)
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


# ---------------------------------------------------------------------------------- batch: oracle.csv

ORACLE_COLUMNS: tuple[str, ...] = (
    "map",
    "trial",
    "seed",
    "start_x_m",
    "start_y_m",
    "start_theta_rad",
    "success",
    "length_m",
    "coverage",
    "start_coverage",
    "n_viewpoints",
    "n_candidates",
    "method",
    "setcover_m",
    "costaware_m",
    "spacing_m",
    "wall_s",
    "error",
)
"""Columns of ``oracle.csv``: one row per (map, trial); ``success`` = the target coverage was reached,
``length_m`` the bound (the shorter variant, named by ``method``), ``setcover_m`` / ``costaware_m`` the
length of each variant; the start pose is the one ``frontier4d evaluate`` uses for (seed, map, trial)."""


_ORACLE_NUMBERS = ("seed", "start_x_m", "start_y_m", "start_theta_rad", "length_m", "coverage")
_ORACLE_NUMBERS += ("start_coverage", "n_viewpoints", "n_candidates", "setcover_m", "costaware_m")
_ORACLE_NUMBERS += ("spacing_m", "wall_s")


def _oracle_ok(row: dict[str, str]) -> bool:
    """A row :func:`read_oracle` keeps (:func:`~frontier4d.eval.records.outcome_row_ok`)."""
    return outcome_row_ok(row, _ORACLE_NUMBERS, "length_m")


def read_oracle(path: str | Path, *, repair: bool = False) -> list[dict[str, str]]:
    """Rows of an ``oracle.csv`` (string dicts; a torn last line, or a row whose numbers do not parse, is
    dropped)."""
    return read_stream_csv(
        Path(path), ORACLE_COLUMNS, repair=repair, kind="an oracle file", row_ok=_oracle_ok
    )


@dataclass(frozen=True)
class _OracleJob:
    map_name: str
    trial: int
    seed: int
    start_pose: tuple[float, float, float]


def _oracle_row(
    occ_map: Any,
    job: _OracleJob,
    sim_config: SimConfig,
    coverage: float,
    spacing_m: float,
    tours_dir: str | None,
) -> dict[str, Any]:
    t0 = time.perf_counter()
    x, y, th = job.start_pose
    row: dict[str, Any] = {c: None for c in ORACLE_COLUMNS}
    row.update(
        map=job.map_name,
        trial=job.trial,
        seed=job.seed,
        start_x_m=x,
        start_y_m=y,
        start_theta_rad=th,
        success=False,
        spacing_m=float(spacing_m),
    )
    try:
        tour = oracle_tour(occ_map, job.start_pose, sim_config, coverage=coverage, spacing_m=spacing_m)
        row.update(
            success=tour.reached,
            length_m=tour.length_m,
            coverage=tour.coverage,
            start_coverage=tour.start_coverage,
            n_viewpoints=len(tour.order),
            n_candidates=tour.n_candidates,
            method=tour.method,
            setcover_m=tour.lengths_m.get("setcover"),
            costaware_m=tour.lengths_m.get("costaware"),
        )
        if tours_dir is not None:
            from frontier4d.eval.records import safe_name

            path = Path(tours_dir) / f"{safe_name(job.map_name)}__{job.trial}.npz"
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(path.name + ".tmp.npz")
            np.savez_compressed(
                tmp,
                tour_xy=tour.tour_xy.astype(np.float32),
                start_pose=np.asarray(job.start_pose, dtype=np.float64),
            )
            os.replace(tmp, path)
    except Exception as exc:  # one failing start is a recorded failure, never a crash of the batch
        interrupt.check()  # ... unless it is a Ctrl-C in disguise: then the run stops, unrecorded
        row.update(success=False, error=f"{type(exc).__name__}: {exc}"[:400])
    row["wall_s"] = round(time.perf_counter() - t0, 4)
    return row


def _oracle_worker(args: tuple) -> dict[str, Any]:
    return _oracle_row(*args)


def _check_oracle_json(out: Path, record: dict[str, Any]) -> None:
    path = out / ORACLE_JSON
    old = read_run_record(path, "the record of an oracle run", ("maps",))
    if old is not None:
        for key in ("seed", "coverage", "spacing_m", "sim_config", "starts"):
            if old.get(key) != record[key]:
                what = (
                    "other start poses" if key == "starts" else f"{key}={old.get(key)!r}, not {record[key]!r}"
                )
                raise EvaluationError(
                    f"{out} holds oracle tours for {what}; use the same settings to resume or another --out"
                )
        for name, fp in record["maps"].items():
            prev = old.get("maps", {}).get(name)
            if prev is not None and prev != fp:
                raise EvaluationError(
                    f"{out}: map {name!r} was recorded with a different grid; use another --out folder"
                )
        record = {
            **record,
            "maps": {**old.get("maps", {}), **record["maps"]},
            "trials": max(int(old.get("trials", 0)), record["trials"]),
        }
    tmp = path.with_name(ORACLE_JSON + ".tmp")
    tmp.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def run_oracle(
    maps: Iterable[Any],
    trials: int | None,
    seed: int,
    workers: int = 1,
    out_dir: str | Path = "oracle_out",
    sim_config: SimConfig = SimConfig(),  # noqa: B008
    coverage: float = 0.95,
    spacing_m: float = DEFAULT_SPACING_M,
    progress: bool = True,
    *,
    backend: Any = None,
    starts: Any = None,
) -> Path:
    """The oracle tour of every (map, trial) start of an evaluation run; streams ``out_dir/oracle.csv``.

    Start poses are exactly those of :func:`frontier4d.eval.evaluate` with the same ``seed``, maps and
    simulator settings (the harness's own job builder and start sampler draw them). Re-running with the
    same ``out_dir`` skips the (map, trial) pairs already recorded; other seeds, coverage, spacing or
    simulator settings are refused. Tours (viewpoints in visiting order) go to ``out_dir/tours/``.
    ``starts``: the evaluation's given start poses (as :func:`~frontier4d.eval.evaluate` takes them,
    ``trials`` None), instead of the seeded draws.
    """
    from frontier4d.eval.harness import (
        Backend,
        _load_maps,
        _map_record,
        build_jobs,
        init_pool_worker,
        refuse_in_worker_bootstrap,
        run_pool,
    )

    backend = backend or Backend()
    trials, starts = trials_and_starts(trials, starts, MAX_TRIALS)
    refuse_in_worker_bootstrap("run_oracle()")
    workers = check_int("workers", workers, 1)
    seed = check_int("seed", seed, 0)
    _check_args(coverage, spacing_m, sim_config)
    env_config = EnvConfig(sim=sim_config)
    entries = _load_maps(maps, env_config, backend)
    if starts is not None:
        starts = check_starts(starts, {e.name: e.occ_map for e in entries}, sim_config, MAX_TRIALS)
    out = output_folder(out_dir, "oracle folder")
    _check_oracle_json(
        out,
        {
            "seed": seed,
            "trials": trials,
            "coverage": float(coverage),
            "spacing_m": float(spacing_m),
            "sim_config": json.loads(json.dumps(to_dict(sim_config))),
            "starts": starts_record(starts),
            "maps": {e.name: _map_record(e)["grid_crc32"] for e in entries},
        },
    )
    csv_path = out / ORACLE_CSV
    done = {(r["map"], int(r["trial"])) for r in read_oracle(csv_path, repair=True)}
    occ = {e.name: e.occ_map for e in entries}
    jobs = [
        _OracleJob(j.map_name, j.trial, seed, j.start_pose)
        for j in build_jobs(entries, ["oracle"], trials, seed, env_config, backend, None, starts)
        if (j.map_name, j.trial) not in done
    ]
    if not jobs:
        return out
    from tqdm import tqdm

    tours = str(out / "tours")
    args = [(occ[j.map_name], j, sim_config, float(coverage), float(spacing_m), tours) for j in jobs]
    new = not csv_path.exists() or csv_path.stat().st_size == 0
    bar = tqdm(total=len(jobs), file=sys.stderr, disable=not progress, desc="oracle", unit="tour")
    with interrupt.installed(), open(csv_path, "a", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        if new:
            w.writerow(ORACLE_COLUMNS)

        def record(row: dict[str, Any]) -> None:
            w.writerow([csv_cell(row[c]) for c in ORACLE_COLUMNS])
            f.flush()
            os.fsync(f.fileno())
            bar.update(1)
            interrupt.check()  # a Ctrl-C swallowed during the tour stops the run here

        try:
            if workers == 1 or len(jobs) == 1:
                for a in args:
                    record(_oracle_row(*a))
            else:
                # rows in the order the tours finish; workers ignore Ctrl-C and are terminated on one
                n_proc = min(workers, len(jobs))
                run_pool(_oracle_worker, args, n_proc, record, init_pool_worker, (os.getpid(),))
        finally:
            bar.close()
    return out


# ----------------------------------------------------------------------------------------- ratio table

RATIO_COLUMNS: tuple[str, ...] = ("map", "policy", "n", "mean", "median", "p10", "p90", "min", "max")
"""Columns of ``oracle_ratio.csv``: statistics of path_length_m / oracle length_m over the episodes that
reached the goal and whose start has a successful oracle tour; ``map`` = ``ALL`` pools every map."""


@dataclass(frozen=True)
class RatioRow:
    map: str
    policy: str
    n: int
    mean: float
    median: float
    p10: float
    p90: float
    min: float
    max: float


def ratio_values(eval_dir: str | Path, oracle_dir: str | Path) -> dict[tuple[str, str], list[float]]:
    """``{(map, policy): [path / oracle, ...]}`` joined on (map, trial), in episode order.

    Raises:
        EvaluationError: no episodes / no oracle rows, no start in both, or an episode and its oracle row
            started from different poses (the two runs used different seeds or maps).
    """
    eval_dir = existing_folder(eval_dir, "an evaluation folder holding episodes.csv")
    oracle_dir = existing_folder(oracle_dir, "an oracle folder holding oracle.csv")
    episodes = read_episodes(eval_dir / EPISODES_CSV)
    if not episodes:
        raise EvaluationError(f"{eval_dir / EPISODES_CSV}: no episodes recorded")
    oracle = {(r["map"], int(r["trial"])): r for r in read_oracle(oracle_dir / ORACLE_CSV)}
    if not oracle:
        raise EvaluationError(
            f"{oracle_dir / ORACLE_CSV}: no oracle tours recorded (run `frontier4d oracle` first)"
        )
    _check_matches_eval(eval_dir, _read_record(oracle_dir, ORACLE_JSON), oracle_dir)
    out: dict[tuple[str, str], list[float]] = {}
    if not any((e["map"], int(e["trial"])) in oracle for e in episodes):
        raise EvaluationError(
            f"{eval_dir} and {oracle_dir} share no start (map and trial): the evaluation ran on "
            f"{', '.join(sorted({e['map'] for e in episodes}))}, the oracle on "
            f"{', '.join(sorted({m for m, _ in oracle}))}"
        )
    for e in episodes:
        o = oracle.get((e["map"], int(e["trial"])))
        if o is None:
            continue
        for k in ("start_x_m", "start_y_m"):
            if "" in (e[k], o[k]) or abs(float(e[k]) - float(o[k])) > 1e-6:
                raise EvaluationError(
                    f"map {e['map']!r} trial {e['trial']}: the evaluation started at {k}={e[k]} but the "
                    f"oracle at {o[k]}; run both with the same --seed, maps and --starts"
                )
        if e["success"] != "1" or o["success"] != "1" or not float(o["length_m"]) > 0:
            continue
        out.setdefault((e["map"], e["policy"]), []).append(float(e["path_length_m"]) / float(o["length_m"]))
    return out


ORACLE_IGNORES = ("laser_noise_sigma_m", "start_rotation_scan")
"""Simulator settings the oracle sets itself (a noiseless laser, the start scan), so they may differ."""


def _read_record(folder: Path, name: str) -> dict | None:
    """The JSON object ``folder/name`` (``run.json``, ``oracle.json``), or None: absent or unreadable."""
    try:
        rec = json.loads((folder / name).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) else None


def _check_matches_eval(eval_dir: Path, oracle: dict | None, oracle_dir: Path | str) -> None:
    """EvaluationError when an oracle (its ``oracle.json`` record, or the settings it is about to plan
    with: ``sim_config``, ``coverage``, ``starts``) does not fit the evaluation's ``run.json``: other
    simulator settings (laser, robot, resolution; noise and the start scan aside), a coverage other
    than the evaluation's 95% goal, or other given starts. The ratio would then compare unlike tours.
    Folders without those records are not checked here."""
    ev = _read_record(eval_dir, RUN_JSON)
    if ev is None or oracle is None or not isinstance(ev.get("env_config"), dict):
        return
    env, sim = ev["env_config"], oracle.get("sim_config")
    ev_sim = env.get("sim")
    if isinstance(ev_sim, dict) and isinstance(sim, dict):
        for key in sorted(set(ev_sim) | set(sim)):
            if key not in ORACLE_IGNORES and ev_sim.get(key) != sim.get(key):
                raise EvaluationError(
                    f"{eval_dir} ran with sim.{key}={ev_sim.get(key)!r} but the oracle tours of {oracle_dir} "
                    f"with {sim.get(key)!r}; plan them with the evaluation's `--env sim.{key}=...`"
                )
    goal, coverage = env.get("explored_ratio_goal"), oracle.get("coverage")
    if goal is not None and coverage is not None and goal != coverage:
        raise EvaluationError(
            f"{eval_dir} ran to explored_ratio_goal={goal} but the oracle tours of {oracle_dir} cover "
            f"{coverage}; plan them with `--coverage {goal}`"
        )
    if ev.get("starts") != oracle.get("starts"):
        what = "given --starts" if ev.get("starts") is not None else "the seeded starts"
        raise EvaluationError(
            f"{eval_dir} ran from {what} but the oracle tours of {oracle_dir} from other start poses; plan "
            "them with the evaluation's --starts (or none) and --seed"
        )


def _stats(m: str, p: str, v: list[float]) -> RatioRow:
    a = np.asarray(v, dtype=np.float64)
    return RatioRow(
        m,
        p,
        int(a.size),
        math.fsum(v) / a.size,  # exactly rounded: the same whatever order the episodes finished in
        float(np.median(a)),
        float(np.percentile(a, 10)),
        float(np.percentile(a, 90)),
        float(a.min()),
        float(a.max()),
    )


def ratio_table(
    eval_dir: str | Path, oracle_dir: str | Path, out_dir: str | Path | None = None, figure: bool = True
) -> list[RatioRow]:
    """Per map and policy (and pooled over maps, ``map = ALL``): mean / median / p10 / p90 of
    path length / oracle tour length on the same start. Writes ``oracle_ratio.csv``, ``oracle_ratio.md``
    and ``figures/oracle_ratio.png`` (distribution per policy) to ``out_dir`` (default ``oracle_dir``)."""
    values = ratio_values(eval_dir, oracle_dir)
    out = Path(out_dir) if out_dir is not None else Path(oracle_dir)
    maps: list[str] = []
    policies: list[str] = []
    for m, p in values:
        maps += [m] if m not in maps else []
        policies += [p] if p not in policies else []
    rows = [_stats(m, p, values[(m, p)]) for m in maps for p in policies if (m, p) in values]
    pooled = {p: [x for (m, q), v in values.items() if q == p for x in v] for p in policies}
    rows += [_stats("ALL", p, pooled[p]) for p in policies if pooled[p]]
    output_folder(out, "oracle-ratio folder")
    with open(out / RATIO_CSV, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(RATIO_COLUMNS)
        for r in rows:
            w.writerow([csv_cell(getattr(r, c)) for c in RATIO_COLUMNS])
    (out / RATIO_MD).write_text(ratio_markdown(rows), encoding="utf-8")
    if figure and rows:
        from frontier4d.viz.scalability import plot_ratio_distribution

        plot_ratio_distribution(pooled, out / "figures" / "oracle_ratio.png")
    return rows


def ratio_markdown(rows: list[RatioRow]) -> str:
    """The ratio table as Markdown (2 decimals)."""
    head = ["map", "policy", "n", "mean", "median", "p10", "p90", "min", "max"]
    return markdown_table(
        head, [[r.map, r.policy, str(r.n)] + [f"{getattr(r, c):.2f}" for c in head[3:]] for r in rows]
    )


# ------------------------------------------------------------------------------------------------ CLI


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "oracle",
        help="full-knowledge oracle tour for every evaluation start (near-lower bound on the path)",
        description="Plan, for every (map, trial) start that `frontier4d evaluate --seed S` uses, a short "
        "tour from which the laser sees the target coverage of the free space, knowing the map in advance "
        "(greedy / cost-aware set cover + 2-opt). Writes DIR/oracle.csv (streamed, resumable).",
    )
    from frontier4d.cli import path_arg
    from frontier4d.eval.cli import add_run_arguments

    add_run_arguments(
        p,
        trials_help="start poses per map (as in evaluate)",
        seed_help="run seed (the same as evaluate's gives its starts)",
    )
    p.add_argument("--coverage", type=float, default=0.95, help="target explored ratio (default 0.95)")
    p.add_argument(
        "--spacing",
        type=float,
        default=DEFAULT_SPACING_M,
        metavar="M",
        help=f"viewpoint lattice spacing in metres (default {DEFAULT_SPACING_M})",
    )
    p.add_argument(
        "--env",
        action="append",
        default=[],
        metavar="sim.FIELD=VALUE",
        help="a simulator setting, as evaluate's --env sim.* (e.g. sim.laser_range_m=4): give the "
        "evaluation's own so that the tours see with the same laser; repeatable",
    )
    p.add_argument(
        "--eval",
        type=path_arg,
        default=None,
        metavar="EVAL_DIR",
        help="also write the path/oracle ratio table against this evaluation folder",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run_cli)

    r = sub.add_parser(
        "oracle-ratio",
        help="path length / oracle tour length per map and policy",
        description="Join EVAL_DIR/episodes.csv with ORACLE_DIR/oracle.csv by (map, trial) "
        "and write ORACLE_DIR/oracle_ratio.csv, .md and figures/oracle_ratio.png.",
    )
    r.add_argument("eval_dir", type=path_arg, metavar="EVAL_DIR")
    r.add_argument("oracle_dir", type=path_arg, metavar="ORACLE_DIR")
    r.add_argument("--no-figures", action="store_true", help="skip the figure")
    r.set_defaults(func=_run_ratio_cli)


def _run_cli(args: argparse.Namespace) -> int:
    from frontier4d.eval.cli import run_trials

    other = [e for e in args.env if not e.strip().startswith("sim.")]
    if other:
        raise ConfigError(
            f"--env {other[0]}: the oracle takes only simulator settings (sim.FIELD=VALUE); --coverage sets "
            "its goal"
        )
    sim_config = override(EnvConfig(), args.env).sim
    if args.eval is not None:  # a bad --eval fails now, not after the tours are planned
        eval_dir = existing_folder(args.eval, "an evaluation folder holding episodes.csv")
        if not (eval_dir / EPISODES_CSV).is_file():
            raise EvaluationError(f"--eval {eval_dir}: no {EPISODES_CSV} (run `frontier4d evaluate` first)")
        if not read_episodes(eval_dir / EPISODES_CSV):
            raise EvaluationError(f"--eval {eval_dir / EPISODES_CSV}: no episodes recorded")
        planned = {
            "sim_config": json.loads(json.dumps(to_dict(sim_config))),
            "coverage": float(args.coverage),
            "starts": starts_record(None if args.starts is None else normalise_starts(args.starts)),
        }
        _check_matches_eval(eval_dir, planned, args.out)
    out = run_oracle(
        args.maps,
        run_trials(args),
        args.seed,
        workers=args.workers,
        out_dir=args.out,
        coverage=args.coverage,
        spacing_m=args.spacing,
        sim_config=sim_config,
        progress=not args.no_progress,
        starts=args.starts,
    )
    rows = read_oracle(out / ORACLE_CSV)
    ok = [r for r in rows if r["success"] == "1"]
    print(f"oracle: {len(ok)}/{len(rows)} tours reached the target -> {out / ORACLE_CSV}", file=sys.stderr)
    if args.eval is not None:
        print(ratio_markdown(ratio_table(args.eval, out)), end="")
    return 0


def _run_ratio_cli(args: argparse.Namespace) -> int:
    print(ratio_markdown(ratio_table(args.eval_dir, args.oracle_dir, figure=not args.no_figures)), end="")
    return 0
