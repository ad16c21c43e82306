"""Plain reference implementation of :mod:`frontier4d.mapping` for property tests and the benchmark.

Same definitions, independent code: the walkable map by ``scipy.ndimage.binary_dilation`` with a disc
built by brute force, the graph as an explicit sparse matrix solved by ``scipy.sparse.csgraph.dijkstra``,
the contour / frontier sets by whole-array neighbour tests and the frontier groups by
``scipy.ndimage.label``. Slow; never used by the library itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from frontier4d.errors import PoseError
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN

_NEIGHBOURS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


def reference_walkable(belief: np.ndarray, robot_radius_cells: float) -> np.ndarray:
    """FREE and no OCCUPIED cell centre within ``robot_radius_cells`` (dilation with a brute-force disc)."""
    b = np.asarray(belief)
    k = int(np.floor(robot_radius_cells))
    disc = np.zeros((2 * k + 1, 2 * k + 1), dtype=bool)
    for i in range(2 * k + 1):
        for j in range(2 * k + 1):
            disc[i, j] = (i - k) ** 2 + (j - k) ** 2 <= robot_radius_cells**2 + 1e-9
    inflated = ndimage.binary_dilation(b == OCCUPIED, structure=disc, border_value=0)
    return (b == FREE) & ~inflated


def reference_start(walkable: np.ndarray, rc: tuple[int, int], max_cells: int) -> tuple[int, int]:
    """Nearest walkable cell to ``rc`` within ``max_cells`` (Chebyshev), Euclidean then row then col."""
    h, w = walkable.shape
    r, c = rc
    if not (0 <= r < h and 0 <= c < w):
        raise PoseError(f"start cell {rc} is outside the grid")
    best = None
    for rr in range(max(0, r - max_cells), min(h, r + max_cells + 1)):
        for cc in range(max(0, c - max_cells), min(w, c + max_cells + 1)):
            if walkable[rr, cc]:
                key = ((rr - r) ** 2 + (cc - c) ** 2, rr, cc)
                if best is None or key < best:
                    best = key
    if best is None:
        raise PoseError(f"start cell {rc} is not walkable and no walkable cell is near")
    return best[1], best[2]


def reference_graph(walkable: np.ndarray) -> sparse.csr_matrix:
    """Sparse adjacency of the walkable grid: 8-connected, weights 1 / sqrt(2), a diagonal edge only when
    both orthogonal cells are walkable."""
    h, w = walkable.shape
    idx = np.arange(h * w).reshape(h, w)
    pad = np.zeros((h + 2, w + 2), dtype=bool)
    pad[1:-1, 1:-1] = walkable
    src, dst, wts = [], [], []
    for dr, dc in _NEIGHBOURS:
        nb = pad[1 + dr : h + 1 + dr, 1 + dc : w + 1 + dc]
        ok = walkable & nb
        if dr != 0 and dc != 0:
            ok &= pad[1 + dr : h + 1 + dr, 1 : w + 1] & pad[1 : h + 1, 1 + dc : w + 1 + dc]
        rr, cc = np.nonzero(ok)
        src.append(idx[rr, cc])
        dst.append(idx[rr + dr, cc + dc])
        wts.append(np.full(rr.size, np.sqrt(2.0) if dr and dc else 1.0))
    s, d, wt = np.concatenate(src), np.concatenate(dst), np.concatenate(wts)
    return sparse.csr_matrix((wt, (s, d)), shape=(h * w, h * w))


def reference_dijkstra(walkable: np.ndarray, start_rc: tuple[int, int], max_cells: int = 4):
    """``(dist [H, W], contour_flat sorted, source_rc)`` via ``scipy.sparse.csgraph.dijkstra``."""
    walkable = np.asarray(walkable, dtype=bool)
    h, w = walkable.shape
    src = reference_start(walkable, start_rc, max_cells)
    dist = csgraph.dijkstra(reference_graph(walkable), directed=True, indices=src[0] * w + src[1])
    dist = dist.reshape(h, w)
    pad = np.zeros((h + 2, w + 2), dtype=bool)
    pad[1:-1, 1:-1] = walkable
    all_nb_walkable = np.ones((h, w), dtype=bool)
    for dr, dc in _NEIGHBOURS:
        all_nb_walkable &= pad[1 + dr : h + 1 + dr, 1 + dc : w + 1 + dc]
    contour = np.flatnonzero((np.isfinite(dist) & ~all_nb_walkable).reshape(-1))
    return dist, contour, src


@dataclass
class ReferenceState:
    walkable: np.ndarray
    dist: np.ndarray
    contour: np.ndarray
    frontier: np.ndarray
    obstacle: np.ndarray
    n_frontier_groups: int
    source_rc: tuple[int, int]
    points: np.ndarray


def reference_state(
    belief: np.ndarray,
    robot_rc: tuple[int, int],
    resolution_m: float,
    robot_radius_m: float,
    max_cells: int = 4,
) -> ReferenceState:
    """Everything :func:`frontier4d.mapping.build_state` computes (without voxels, in the world frame)."""
    b = np.asarray(belief)
    h, w = b.shape
    walk = reference_walkable(b, robot_radius_m / resolution_m)
    dist, contour, src = reference_dijkstra(walk, robot_rc, max_cells)
    pad = np.full((h + 2, w + 2), OCCUPIED, dtype=b.dtype)
    pad[1:-1, 1:-1] = b
    near_unknown = np.zeros((h, w), dtype=bool)
    for dr, dc in _NEIGHBOURS:
        near_unknown |= pad[1 + dr : h + 1 + dr, 1 + dc : w + 1 + dc] == UNKNOWN
    is_f = near_unknown.reshape(-1)[contour]
    frontier, obstacle = contour[is_f], contour[~is_f]
    mask = np.zeros(h * w, dtype=bool)
    mask[frontier] = True
    _, n_groups = ndimage.label(mask.reshape(h, w), structure=np.ones((3, 3), dtype=int))
    flat_d = dist.reshape(-1)
    rows = []
    for flag, cells in ((1.0, frontier), (0.0, obstacle)):
        cells = cells[np.lexsort((cells, flat_d[cells]))]
        r, c = cells // w, cells % w
        rows.append(
            np.stack(
                [
                    (c + 0.5) * resolution_m,
                    (r + 0.5) * resolution_m,
                    np.full(cells.size, flag),
                    flat_d[cells] * resolution_m,
                ],
                axis=1,
            )
        )
    return ReferenceState(
        walkable=walk,
        dist=dist,
        contour=contour,
        frontier=np.sort(frontier),
        obstacle=np.sort(obstacle),
        n_frontier_groups=int(n_groups),
        source_rc=src,
        points=np.concatenate(rows).astype(np.float32),
    )
