"""Compact clouds: from the padded observation to (points, n_frontier), voxel down-sampling, batching.

A compact cloud is ``points`` float ``[n, C]`` (only valid rows, frontier rows first; ``C`` = 4 columns
(x, y, b, d), then the group channel of :func:`group_channel` and the tour channel of
:func:`tour_channel` when the net reads them) plus
``n_frontier`` and, for the shared-graph nets, its spatial kNN ``graph`` (computed once, when the state is
observed). The replay buffer stores these instead of the padded ``N_max`` arrays. The network runs on a
*packed* batch (:func:`pack`): the clouds concatenated row-wise, no padding at all, so a batch costs
exactly its number of points and a cloud gives the same Q-values alone or in any batch. :func:`collate`
(padded ``[B, N_b, 4]`` + masks) is the padded interface of :meth:`FrontierQNet.forward`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
import torch

from frontier4d.errors import ActionError, ConfigError
from frontier4d.nets.knn import spatial_knn


@dataclass(frozen=True)
class CompactCloud:
    """One state: ``points[:n_frontier]`` are frontier points; ``rows[i]`` is row i's observation index;
    ``graph`` (``int [n, k]`` local rows, or None) its spatial kNN graph; ``allowed`` (``bool
    [n_frontier]``, or None = every row) the frontier rows a net with ``NetConfig.action_mask`` may choose."""

    points: np.ndarray
    n_frontier: int
    rows: np.ndarray
    graph: np.ndarray | None = None
    allowed: np.ndarray | None = None

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])


def voxel_keep(points: np.ndarray, voxel_size_m: float) -> np.ndarray:
    """Indices (sorted) of one point per occupied voxel: the one of least ``d`` (ties: lowest index; a NaN
    ``d`` only where the voxel has no other).

    The voxel grid is anchored at the frame origin, so a cloud that already holds one point per voxel is
    kept whole (down-sampling twice with the same size changes nothing). One pass over the points into a
    dense array of the voxels their bounding box spans, or, when that box is much larger than the cloud,
    a sort by (voxel, d, index): the same indices either way.
    """
    n = points.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    xy = points[:, :2].astype(np.float64)
    keys = np.floor(xy / voxel_size_m).astype(np.int64)
    lo = keys.min(axis=0)
    span = keys.max(axis=0).astype(np.float64) - lo + 1.0
    d = np.ascontiguousarray(points[:, 3])
    if np.isfinite(xy).all() and span[0] * span[1] <= VOXEL_DENSE_FACTOR * n + VOXEL_DENSE_MIN:
        span = span.astype(np.int64)
        cell = (keys[:, 0] - lo[0]) * span[1] + (keys[:, 1] - lo[1])
        return _least_per_voxel(cell, d, int(span[0] * span[1]))
    order = np.lexsort((np.arange(n), d, keys[:, 1], keys[:, 0]))
    ks = keys[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = np.any(ks[1:] != ks[:-1], axis=1)
    return np.sort(order[first])


VOXEL_DENSE_FACTOR = 8
VOXEL_DENSE_MIN = 1 << 16
""":func:`voxel_keep` counts voxels in a dense array when the points' box spans at most
``VOXEL_DENSE_FACTOR * n + VOXEL_DENSE_MIN`` voxels (a sort otherwise)."""


@numba.njit(cache=True)
def _least_per_voxel(cell, d, n_cells):  # pragma: no cover - numba
    # per voxel the point of least d, the first of equals, a NaN only where nothing else is (the order
    # np.lexsort gives): the points in index order, each replacing the voxel's best only when smaller
    best = np.full(n_cells, -1, dtype=np.int64)
    for i in range(cell.shape[0]):
        g = cell[i]
        b = best[g]
        if b < 0 or d[i] < d[b] or (np.isnan(d[b]) and not np.isnan(d[i])):
            best[g] = i
    keep = np.zeros(cell.shape[0], dtype=np.bool_)
    for g in range(n_cells):
        if best[g] >= 0:
            keep[best[g]] = True
    return np.flatnonzero(keep)


def group_channel(group_size: np.ndarray) -> np.ndarray:
    """The fifth input channel: ``log2(1 + cells of the point's frontier group) / 4`` (0 for obstacles).

    1 cell -> 0.25, 8 cells (0.5 m of frontier at 16 px/m) -> 0.79, 255 cells -> 2: a bounded, smooth
    scale on which small slivers and large openings differ."""
    return (np.log2(1.0 + np.asarray(group_size, dtype=np.float64)) / 4.0).astype(np.float32)


TOUR_CHANNEL_CAP_M = 16.0
"""Tour costs at or above this many metres (and the groups the tour does not consider) read the same."""


def tour_channel(tour_cost_m: np.ndarray) -> np.ndarray:
    """The tour input channel: ``2 * min(cost, cap) / cap`` with ``cap =`` :data:`TOUR_CHANNEL_CAP_M`, so
    the tour's choice reads 0, a stop 4 m worse 0.5, and a group the tour leaves out (``inf``) 2."""
    c = np.minimum(np.asarray(tour_cost_m, dtype=np.float64), TOUR_CHANNEL_CAP_M)
    return (2.0 * c / TOUR_CHANNEL_CAP_M).astype(np.float32)


def _frontier_column(obs: dict, key: str, flag: str, rows: np.ndarray, nf: int, fn) -> np.ndarray:
    """``fn`` of the observation's per-row ``key`` at ``rows``, 0 on the obstacle rows (after ``nf``)."""
    if key not in obs:
        raise ConfigError(
            f"this net reads the {key} channel (NetConfig.{flag}) but the observation has no {key!r}"
            + (
                " (an ExploreEnv observation has it)"
                if key == "group_size"
                else " (the dgcnn policy and frontier4d imitate add it: agents.dgcnn.decision_inputs)"
            )
        )
    col = np.asarray(obs[key])
    if col.shape[0] < (int(rows[:nf].max()) + 1 if nf else 0):
        raise ConfigError(f"the observation's {key!r} has {col.shape[0]} rows, fewer than its frontier rows")
    out = np.zeros(len(rows), dtype=np.float32)
    out[:nf] = fn(col[rows[:nf]])
    return out


def compact_from_obs(
    obs: dict,
    voxel_size_m: float | None = None,
    k: int | None = None,
    group_feature: bool = False,
    tour_feature: bool = False,
) -> CompactCloud:
    """The observation dict (points / frontier_mask / valid_mask) as a compact cloud, optionally
    voxel-down-sampled (frontier and obstacle points separately, so no frontier voxel is lost), with its
    spatial ``k``-NN graph when ``k`` is given (:func:`frontier4d.nets.knn.spatial_knn`).
    ``group_feature``: append :func:`group_channel` of the observation's ``group_size`` as a fifth
    column (group sizes are counted on the full frontier set, so down-sampling does not change them);
    ``tour_feature``: then :func:`tour_channel` of the observation's ``tour_cost`` (per frontier row)."""
    pts = np.asarray(obs["points"], dtype=np.float32)
    valid = np.asarray(obs["valid_mask"]).astype(bool)
    front = np.asarray(obs["frontier_mask"]).astype(bool) & valid
    f_rows = np.flatnonzero(front)
    o_rows = np.flatnonzero(valid & ~front)
    if voxel_size_m is not None:
        f_rows = f_rows[voxel_keep(pts[f_rows], voxel_size_m)]
        o_rows = o_rows[voxel_keep(pts[o_rows], voxel_size_m)]
    rows = np.concatenate([f_rows, o_rows]).astype(np.int64)
    p = pts[rows]
    nf = len(f_rows)
    extra = [
        _frontier_column(obs, key, flag, rows, nf, fn)
        for key, flag, fn, on in (
            ("group_size", "group_feature", group_channel, group_feature),
            ("tour_cost", "tour_feature", tour_channel, tour_feature),
        )
        if on
    ]
    if extra:
        p = np.concatenate([p, np.stack(extra, axis=1)], axis=1)
    graph = spatial_knn(p[:, :2], k) if k is not None else None
    return CompactCloud(points=p, n_frontier=int(nf), rows=rows, graph=graph)


def obs_action(cloud: CompactCloud, action: int) -> int:
    """Compact frontier index -> the observation row index the environment expects."""
    if not 0 <= action < cloud.n_frontier:
        raise ActionError(f"action {action} is not a frontier index (0 .. {cloud.n_frontier - 1})")
    return int(cloud.rows[action])


def collate(
    clouds: list[tuple[np.ndarray, int]],
    device: torch.device | str = "cpu",
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Pad ``[(points [n_i, C], n_frontier_i), ...]`` to ``max n_i`` -> (points, valid, frontier) tensors."""
    b = len(clouds)
    n = max((c[0].shape[0] for c in clouds), default=0)
    n = max(n, 1)
    n_cols = int(clouds[0][0].shape[1]) if clouds else 4
    pts = np.zeros((b, n, n_cols), dtype=np.float32)
    valid = np.zeros((b, n), dtype=bool)
    front = np.zeros((b, n), dtype=bool)
    for i, (p, nf) in enumerate(clouds):
        m = p.shape[0]
        pts[i, :m] = p
        valid[i, :m] = True
        front[i, :nf] = True
    dev = torch.device(device)
    return (torch.from_numpy(pts).to(dev), torch.from_numpy(valid).to(dev), torch.from_numpy(front).to(dev))


@dataclass
class PackedBatch:
    """B clouds concatenated row-wise (M rows in all, F frontier rows), ready for the network.

    ``points [M, 4]`` and every tensor live on the target device; cloud ``b`` owns rows
    ``offsets[b] .. offsets[b+1]``, ``seg [M]`` names each row's cloud, ``anchor [M]`` is, for each row,
    the global row of its cloud's least-``d`` point (the normalisation anchor). ``front_rows [F]`` are the
    frontier rows, cloud by cloud (``front_offsets``, ``front_seg``); Q-values come out in that order.
    ``graph`` / ``graph_np``
    (``[M, k]`` global rows) is the shared spatial graph, None for the dynamic-graph net.
    """

    points: torch.Tensor
    offsets: np.ndarray
    seg: torch.Tensor
    anchor: torch.Tensor
    front_rows: torch.Tensor
    front_offsets: np.ndarray
    front_seg: torch.Tensor
    graph_np: np.ndarray | None
    graph: torch.Tensor | None

    @property
    def batch_size(self) -> int:
        return int(len(self.offsets) - 1)

    @property
    def n_frontier(self) -> np.ndarray:
        return np.diff(self.front_offsets)


CloudLike = CompactCloud | tuple


def _parts(c: CloudLike) -> tuple[np.ndarray, int, np.ndarray | None]:
    if isinstance(c, CompactCloud):
        return c.points, c.n_frontier, c.graph
    if len(c) == 2:
        return c[0], int(c[1]), None
    return c[0], int(c[1]), c[2]


def pack(
    clouds: Sequence[CloudLike],
    k: int | None = None,
    device: torch.device | str = "cpu",
    frontier_rows: Sequence[np.ndarray] | None = None,
) -> PackedBatch:
    """Pack compact clouds (``CompactCloud`` or ``(points, n_frontier[, graph])``) into one batch.

    ``k``: build the shared spatial graph, reusing each cloud's stored graph when it has ``k`` columns and
    computing it (:func:`spatial_knn`) otherwise; None = no graph (dynamic-graph net).
    ``frontier_rows``: per cloud, the local frontier rows (default: rows ``0 .. n_frontier - 1``).
    """
    parts = [_parts(c) for c in clouds]
    b = len(parts)
    lengths = np.array([p[0].shape[0] for p in parts], dtype=np.int64)
    offsets = np.zeros(b + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    cols = {int(np.shape(p[0])[1]) for p in parts if np.ndim(p[0]) == 2} or {4}
    if len(cols) != 1:
        raise ConfigError(f"pack: the clouds have different column counts {sorted(cols)}")
    (n_cols,) = cols
    pts = (
        np.concatenate([np.asarray(p[0], dtype=np.float32) for p in parts])
        if b
        else np.zeros((0, n_cols), np.float32)
    ).reshape(-1, n_cols)
    if frontier_rows is None:
        frontier_rows = [np.arange(p[1], dtype=np.int64) for p in parts]
    n_front = np.array([len(f) for f in frontier_rows], dtype=np.int64)
    front_offsets = np.zeros(b + 1, dtype=np.int64)
    np.cumsum(n_front, out=front_offsets[1:])
    front = (
        np.concatenate([np.asarray(f, dtype=np.int64) + offsets[i] for i, f in enumerate(frontier_rows)])
        if b
        else np.zeros(0, np.int64)
    )
    anchor = np.zeros(b, dtype=np.int64)
    for i, p in enumerate(parts):
        if lengths[i]:
            anchor[i] = offsets[i] + int(np.argmin(p[0][:, 3]))
    graph_np = None
    if k is not None:
        gs = []
        for i, p in enumerate(parts):
            g = p[2]
            if g is None or g.shape != (lengths[i], k):
                g = spatial_knn(np.asarray(p[0][:, :2], dtype=np.float32), k)
            gs.append(g.astype(np.int32) + np.int32(offsets[i]))
        graph_np = np.ascontiguousarray(np.concatenate(gs) if gs else np.zeros((0, k), np.int32))
    dev = torch.device(device)
    seg = np.repeat(np.arange(b, dtype=np.int64), lengths)
    return PackedBatch(
        points=torch.from_numpy(pts).to(dev),
        offsets=offsets,
        seg=torch.from_numpy(seg).to(dev),
        anchor=torch.from_numpy(anchor[seg]).to(dev),
        front_rows=torch.from_numpy(front).to(dev),
        front_offsets=front_offsets,
        front_seg=torch.from_numpy(np.repeat(np.arange(b, dtype=np.int64), n_front)).to(dev),
        graph_np=graph_np,
        graph=None if graph_np is None else torch.from_numpy(graph_np).to(dev).long(),
    )


def segment_argmax(values: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Per segment ``offsets[b] .. offsets[b+1]`` of ``values``, the local index of its max (first on ties);
    -1 for an empty segment."""
    out = np.full(len(offsets) - 1, -1, dtype=np.int64)
    for i in range(len(offsets) - 1):
        lo, hi = offsets[i], offsets[i + 1]
        if hi > lo:
            out[i] = int(np.argmax(values[lo:hi]))
    return out
