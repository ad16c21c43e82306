"""Modified Dijkstra (paper Algorithm 1): geodesic distances, parents and the free-space contour in one pass.

The graph: walkable cells (see :mod:`frontier4d.mapping.walkable`), 8-connected, step cost 1 for an
orthogonal step and sqrt(2) for a diagonal one. **Diagonal rule:** a diagonal step from ``(r, c)`` to
``(r+dr, c+dc)`` is allowed only if both orthogonal neighbours ``(r+dr, c)`` and ``(r, c+dc)`` are
walkable, so no path squeezes between two blocked cells (1-px diagonal walls are common in HouseExpo)
and no path clips the corner of a C-space obstacle.

Algorithm 1 differs from textbook Dijkstra in two ways, both kept here: (1) whenever a neighbour
``p_near`` of the cell being closed is not walkable, the cell is added to the contour list ``L_f``
(line 10); (2) there is no goal: the search runs until the open list is empty. A cell outside the grid
counts as a non-walkable neighbour. The contour is therefore exactly "reachable cells with at least one
non-walkable 8-neighbour", listed in the order they were closed (non-decreasing distance).

The contour is then split (paper Fig. 4c) into the frontier set — contour cells with an ``UNKNOWN``
8-neighbour in the belief map — and the obstacle set (all other contour cells). Frontier *groups* are the
8-connected components of frontier cells (``N_frontier`` of the reward, Eq. 5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from frontier4d.errors import ActionError, MapError
from frontier4d.grid import UNKNOWN
from frontier4d.mapping.walkable import DEFAULT_START_SEARCH_CELLS, check_walkable, nearest_walkable

SQRT2 = float(np.sqrt(2.0))
# 8-neighbourhood: four orthogonal steps first, then the four diagonals.
NEIGHBOUR_DR = np.array([-1, 1, 0, 0, -1, -1, 1, 1], dtype=np.int64)
NEIGHBOUR_DC = np.array([0, 0, -1, 1, -1, 1, -1, 1], dtype=np.int64)


@dataclass
class DijkstraResult:
    """Output of :func:`modified_dijkstra`.

    Attributes:
        dist: ``float64 [H, W]`` geodesic distance in cells from the source; ``inf`` where unreachable.
        parent: ``int64 [H * W]`` flat index of each cell's predecessor on a shortest path; ``-1`` for
            the source and for unreachable cells. None from the bucket-queue search
            (:func:`~frontier4d.mapping.dial.dial_dijkstra`), whose paths descend the distances.
        contour: ``int64 [K]`` flat indices of the contour cells (``L_f``), in closing order.
        source_rc: the cell the search started from (the requested start, or the nearest walkable cell).
        requested_rc: the start cell that was asked for.
        moves: ``uint8 [H * W]`` the graph's :func:`move_masks`, kept when ``parent`` is None.
    """

    dist: np.ndarray
    parent: np.ndarray | None
    contour: np.ndarray
    source_rc: tuple[int, int]
    requested_rc: tuple[int, int]
    moves: np.ndarray | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.dist.shape  # type: ignore[return-value]

    @property
    def reachable_cells(self) -> int:
        return int(np.isfinite(self.dist).sum())

    def path_to(self, row: int, col: int) -> np.ndarray:
        """Cells ``int64 [L, 2]`` from the source to ``(row, col)`` along the parents (source first), or
        without parents down the distance field (:func:`descend_path`)."""
        h, w = self.dist.shape
        if not (0 <= row < h and 0 <= col < w):
            raise ActionError(f"cell {(row, col)} is outside the {h}x{w} grid")
        if not np.isfinite(self.dist[row, col]):
            raise ActionError(f"cell {(row, col)} is not reachable from {self.source_rc}")
        if self.parent is None:
            return descend_path(self.dist.reshape(-1), self.moves, int(row) * w + int(col), w)
        return walk_parents(self.parent, int(row) * w + int(col), w)


@numba.njit(cache=True)
def _target_flags(targets, n_cells):  # pragma: no cover - numba
    # (bool [n_cells] flags of the distinct targets, or an empty array when there are none; their count)
    is_target = np.zeros(n_cells if targets.size > 0 else 0, dtype=np.bool_)
    remaining = 0
    for t in targets:
        if not is_target[t]:
            is_target[t] = True
            remaining += 1
    return is_target, remaining


@numba.njit(cache=True)
def _dijkstra_kernel(moves, h, w, s, targets):  # pragma: no cover - numba
    # ``moves``: the graph's move_masks (the steps of each cell, in NEIGHBOUR_DR / NEIGHBOUR_DC order,
    # tried in that order; 255 exactly for a cell with no non-walkable or outside neighbour, i.e. no
    # contour cell). ``targets`` (flat indices): when non-empty, stop as soon as all of them are closed
    # (their distances are final then, and equal to a full run's; the contour and the other cells are
    # left incomplete).
    # Indexed binary heap with decrease-key, written inline: each cell is in the heap at most once, so the
    # heap arrays never grow (re-allocating arrays inside the loop costs numba ~2x here). ``pos`` is read
    # only for cells with a finite tentative distance, so it needs no initialisation; a closed cell has
    # dist <= the current key, so it is never relaxed (nor looked up) again.
    n_cells = h * w
    offs = np.array([-w, w, -1, 1, -w - 1, -w + 1, w - 1, w + 1], dtype=np.int64)
    dist = np.full(n_cells, np.inf)
    parent = np.full(n_cells, -1, dtype=np.int64)
    keys = np.empty(n_cells, dtype=np.float64)
    vals = np.empty(n_cells, dtype=np.int32)
    pos = np.empty(n_cells, dtype=np.int32)
    contour = np.empty(n_cells, dtype=np.int64)  # untouched pages cost nothing
    n_contour = 0
    sqrt2 = np.sqrt(2.0)
    is_target, remaining = _target_flags(targets, n_cells)
    dist[s] = 0.0
    keys[0] = 0.0
    vals[0] = s
    pos[s] = 0
    n = 1
    while n > 0:
        # pop the minimum
        d = keys[0]
        u = vals[0]
        n -= 1
        if n > 0:
            key = keys[n]
            val = vals[n]
            i = 0
            while True:
                child = 2 * i + 1
                if child >= n:
                    break
                right = child + 1
                if right < n and keys[right] < keys[child]:
                    child = right
                if keys[child] >= key:
                    break
                keys[i] = keys[child]
                vals[i] = vals[child]
                pos[vals[i]] = i
                i = child
            keys[i] = key
            vals[i] = val
            pos[val] = i
        if remaining > 0 and is_target[u]:
            remaining -= 1
            if remaining == 0:
                break
        m = moves[u]
        for k in range(8):
            if not (m >> k) & 1:
                continue
            nd = d + sqrt2 if k >= 4 else d + 1.0
            v = u + offs[k]
            if nd < dist[v]:
                # push (first time) or decrease-key, then sift up
                i = n if dist[v] == np.inf else pos[v]
                if i == n:
                    n += 1
                dist[v] = nd
                parent[v] = u
                while i > 0:
                    p = (i - 1) >> 1
                    if keys[p] <= nd:
                        break
                    keys[i] = keys[p]
                    vals[i] = vals[p]
                    pos[vals[i]] = i
                    i = p
                keys[i] = nd
                vals[i] = v
                pos[v] = i
        if m != 255:
            contour[n_contour] = u
            n_contour += 1
    return dist, parent, contour[:n_contour].copy()


_NO_TARGETS = np.zeros(0, dtype=np.int64)


def checked_grid(walkable: np.ndarray) -> np.ndarray:
    """:func:`~frontier4d.mapping.walkable.check_walkable`, and a grid small enough for int32 cell ids."""
    w = check_walkable(walkable)
    if w.size >= 2**31:
        raise MapError(f"grid of {w.shape[0]}x{w.shape[1]} cells is too large (at most 2^31 - 1 cells)")
    return w


@numba.njit(cache=True)
def _move_masks_padded(pad, h, w):  # pragma: no cover - numba
    # pad: uint8 [(H + 2) * (W + 2)], the walkable grid with a ring of zeros (no bounds checks needed);
    # row by row over three padded rows, in uint8 arithmetic (so the loop vectorises: ~40x faster than
    # int arithmetic on flat offsets)
    out = np.empty(h * w, dtype=np.uint8)
    wp = w + 2
    one, two, three, four = np.uint8(1), np.uint8(2), np.uint8(3), np.uint8(4)
    five, six, seven = np.uint8(5), np.uint8(6), np.uint8(7)
    for r in range(h):
        up = pad[r * wp : r * wp + wp]
        mid = pad[(r + 1) * wp : (r + 1) * wp + wp]
        dn = pad[(r + 2) * wp : (r + 2) * wp + wp]
        row = out[r * w : r * w + w]
        for c in range(w):
            n = up[c + 1]
            s = dn[c + 1]
            west = mid[c]
            e = mid[c + 2]
            m = n | (s << one) | (west << two) | (e << three)
            m |= (up[c] & n & west) << four
            m |= (up[c + 2] & n & e) << five
            m |= (dn[c] & s & west) << six
            m |= (dn[c + 2] & s & e) << seven
            row[c] = m
    return out


def move_masks(walk: np.ndarray) -> np.ndarray:
    """``uint8 [H * W]`` of a checked walkable grid: bit k set when the step k of the 8-neighbourhood
    (:data:`NEIGHBOUR_DR`, :data:`NEIGHBOUR_DC`) from the cell is a step of the graph (the neighbour
    inside the grid and walkable, and the diagonal rule); 255 exactly when all eight neighbours are
    walkable, i.e. for a walkable cell that is no contour cell. The cell's own state is not read: no
    step enters a non-walkable cell, so its bits matter only when a search starts there, and they are
    then the steps :func:`modified_dijkstra` takes from such a start."""
    h, w = walk.shape
    pad = np.zeros((h + 2, w + 2), dtype=np.uint8)
    pad[1:-1, 1:-1] = walk
    return _move_masks_padded(pad.reshape(-1), h, w)


@numba.njit(cache=True)
def walk_parents(parent, target, w):  # pragma: no cover - numba
    """Follow ``parent`` (flat, -1 = source) from ``target``; returns ``int64 [L, 2]``, source first."""
    length = 1
    u = target
    while parent[u] >= 0:
        u = parent[u]
        length += 1
    out = np.empty((length, 2), dtype=np.int64)
    u = target
    for i in range(length - 1, -1, -1):
        out[i, 0] = u // w
        out[i, 1] = u % w
        u = parent[u]
    return out


@numba.njit(cache=True)
def descend_path(dist, moves, target, w):  # pragma: no cover - numba
    """A shortest path ``int64 [L, 2]`` (source first) to the flat cell ``target`` read off a distance
    field alone: from each cell, the first step (in :data:`NEIGHBOUR_DR` order) to a neighbour ``u``
    with ``dist[u] + step == dist[v]``, the relaxation that set ``dist[v]``, until distance 0. ``dist``
    (flat) must be a search's final distances, ``moves`` the graph's :func:`move_masks`; ``target`` must
    be reachable. Any shortest path of the graph may come out (the heap's parents may pick another)."""
    sqrt2 = np.sqrt(2.0)
    offs = np.array([-w, w, -1, 1, -w - 1, -w + 1, w - 1, w + 1], dtype=np.int64)
    cells = np.empty(64, dtype=np.int64)
    n = 0
    v = target
    while True:
        if n == cells.shape[0]:
            grown = np.empty(2 * n, dtype=np.int64)
            grown[:n] = cells
            cells = grown
        cells[n] = v
        n += 1
        d = dist[v]
        if d == 0.0:
            break
        m = moves[v]
        nxt = -1
        for k in range(8):
            if (m >> k) & 1:
                u = v + offs[k]
                if dist[u] + (1.0 if k < 4 else sqrt2) == d:
                    nxt = u
                    break
        if nxt < 0:  # not a final distance field: stop rather than loop
            break
        v = nxt
    out = np.empty((n, 2), dtype=np.int64)
    for i in range(n):
        u = cells[n - 1 - i]
        out[i, 0] = u // w
        out[i, 1] = u % w
    return out


def modified_dijkstra(
    walkable: np.ndarray, start_rc: tuple[int, int], max_start_offset_cells: int = DEFAULT_START_SEARCH_CELLS
) -> DijkstraResult:
    """Algorithm 1: one Dijkstra pass from ``start_rc`` over ``walkable``; distances, parents, contour.

    If the start cell is not walkable (noise or inflation can put the robot centre on a C-space obstacle),
    the search starts from the nearest walkable cell within ``max_start_offset_cells`` (Euclidean nearest,
    ties by row then column; see :func:`~frontier4d.mapping.walkable.nearest_walkable`); distances are then
    measured from that cell. Raises :class:`~frontier4d.errors.PoseError` when the start is outside the
    grid or no walkable cell is that close.
    """
    w = checked_grid(walkable)
    src = nearest_walkable(w, start_rc, max_start_offset_cells)
    h, wd = w.shape
    dist, parent, contour = _dijkstra_kernel(move_masks(w), h, wd, src[0] * wd + src[1], _NO_TARGETS)
    return DijkstraResult(
        dist=dist.reshape(h, wd),
        parent=parent,
        contour=contour,
        source_rc=src,
        requested_rc=(int(start_rc[0]), int(start_rc[1])),
    )


def heap_path(
    walkable: np.ndarray,
    source_rc: tuple[int, int],
    target_rc: tuple[int, int],
    moves: np.ndarray | None = None,
) -> np.ndarray:
    """The path ``modified_dijkstra(walkable, source_rc).path_to(*target_rc)`` (cells ``int64 [L, 2]``,
    source first), from a heap search stopped once the target is closed: the search runs the same
    steps as the full one up to that point, and every cell of the path is closed before the target,
    so its parents are already final. ``source_rc`` must be walkable; ``moves`` (the grid's
    :func:`move_masks`) saves computing them again."""
    w = checked_grid(walkable)
    h, wd = w.shape
    src = nearest_walkable(w, source_rc, 0)
    tr, tc = int(target_rc[0]), int(target_rc[1])
    if not (0 <= tr < h and 0 <= tc < wd):
        raise ActionError(f"cell {(tr, tc)} is outside the {h}x{wd} grid")
    target = tr * wd + tc
    m = move_masks(w) if moves is None else moves
    dist, parent, _ = _dijkstra_kernel(m, h, wd, src[0] * wd + src[1], np.array([target], dtype=np.int64))
    if not np.isfinite(dist[target]):
        raise ActionError(f"cell {(tr, tc)} is not reachable from {src}")
    return walk_parents(parent, target, wd)


@numba.njit(cache=True)
def _frontier_flags(belief, contour, dr8, dc8, unknown):  # pragma: no cover - numba
    h, w = belief.shape
    out = np.zeros(contour.shape[0], dtype=np.bool_)
    for i in range(contour.shape[0]):
        u = contour[i]
        r = u // w
        c = u - r * w
        for k in range(8):
            rr = r + dr8[k]
            cc = c + dc8[k]
            if 0 <= rr < h and 0 <= cc < w and belief[rr, cc] == unknown:
                out[i] = True
                break
    return out


def frontier_flags(belief: np.ndarray, contour: np.ndarray) -> np.ndarray:
    """``bool [K]``: which contour cells (flat indices) have an ``UNKNOWN`` 8-neighbour (frontier set)."""
    b = np.ascontiguousarray(belief)
    return _frontier_flags(
        b, np.ascontiguousarray(contour, dtype=np.int64), NEIGHBOUR_DR, NEIGHBOUR_DC, UNKNOWN
    )


@numba.njit(cache=True)
def _label_sorted_cells(cells_sorted, w, dr8, dc8):  # pragma: no cover - numba
    """8-connected component labels of a sorted set of flat cell indices (membership by binary search)."""
    m = cells_sorted.shape[0]
    labels = np.full(m, -1, dtype=np.int64)
    stack = np.empty(m, dtype=np.int64)
    n_labels = 0
    for seed in range(m):
        if labels[seed] >= 0:
            continue
        labels[seed] = n_labels
        top = 0
        stack[top] = seed
        top += 1
        while top > 0:
            top -= 1
            i = stack[top]
            u = cells_sorted[i]
            r = u // w
            c = u - r * w
            for k in range(8):
                cc = c + dc8[k]
                if cc < 0 or cc >= w:
                    continue
                rr = r + dr8[k]
                if rr < 0:
                    continue
                v = rr * w + cc
                j = np.searchsorted(cells_sorted, v)
                if j < m and cells_sorted[j] == v and labels[j] < 0:
                    labels[j] = n_labels
                    stack[top] = j
                    top += 1
        n_labels += 1
    return labels, n_labels


def label_cells(flat_cells: np.ndarray, width: int) -> tuple[np.ndarray, int]:
    """8-connected components of a set of cells given by flat indices (any order, no duplicates).

    Returns ``(labels, n_groups)``: ``labels[i]`` is the group of ``flat_cells[i]``; groups are numbered
    0.. in order of their smallest flat index.
    """
    flat = np.asarray(flat_cells, dtype=np.int64)
    if flat.size == 0:
        return np.zeros(0, dtype=np.int64), 0
    order = np.argsort(flat, kind="stable")
    sorted_cells = np.ascontiguousarray(flat[order])
    if np.any(sorted_cells[1:] == sorted_cells[:-1]):
        raise MapError("label_cells: the cell list has duplicates")
    lab_sorted, n = _label_sorted_cells(sorted_cells, int(width), NEIGHBOUR_DR, NEIGHBOUR_DC)
    labels = np.empty_like(lab_sorted)
    labels[order] = lab_sorted
    return labels, int(n)
