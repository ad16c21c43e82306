"""Distance-only searches on the graph of :mod:`frontier4d.mapping.dijkstra`, with a bucket queue.

Dial's algorithm over the graph's move masks (:func:`~frontier4d.mapping.dijkstra.move_masks`): every
distance it gives is :func:`~frontier4d.mapping.dijkstra.modified_dijkstra`'s, bit for bit (the proof
is in :func:`_dial_search`), about 3-7x faster since it keeps no heap and no parents. It serves

* :func:`geodesic_distances` (a whole distance field), :func:`distances_between` (the distances between
  a few cells, one early-stopped search from each: the tours' stop-to-stop matrix);
* :func:`dial_dijkstra`, Algorithm 1's distances and contour without the heap's parents: every state
  is built from it (:func:`~frontier4d.mapping.build_state`). The robot explorer's paths are read back
  off the distance field (:func:`~frontier4d.mapping.dijkstra.descend_path`, ``exact_parents=False``), a
  shortest path of the same length that may differ from the heap's choice among equally short ones;
  the simulator's come from the heap search, run for the path to the chosen goal only
  (:func:`~frontier4d.mapping.dijkstra.heap_path`).
"""

from __future__ import annotations

import numba
import numpy as np

from frontier4d.errors import MapError
from frontier4d.grid import mask_bbox
from frontier4d.mapping.dijkstra import DijkstraResult, checked_grid, move_masks
from frontier4d.mapping.walkable import DEFAULT_START_SEARCH_CELLS, nearest_walkable


@numba.njit(cache=True)
def _dial_search(moves, w, s, is_target, n_targets, dist, ring, touched, contour):  # pragma: no cover
    # Distances only, with a bucket queue instead of the heap (Dial's algorithm) on the move masks of
    # _move_masks: bucket b holds the cells whose tentative distance lies in [b, b + 1). Every step costs
    # at least 1, so a cell taken from bucket b can only improve cells of buckets b + 1 and b + 2 (a
    # step costs at most sqrt(2) < 2): three buckets in a ring suffice, and every cell of the bucket
    # being emptied is final, in whatever order the bucket is read. Each final distance is then the same
    # float as the heap's, bit for bit: both searches relax with the same sums ``d + 1`` / ``d + sqrt(2)``
    # and stop at the solution of ``dist[v] = min_u fl(dist[u] + step)``, which is unique because every
    # step strictly increases a float of this size. A cell is re-filed only when its bucket changes
    # (then it can only move to a lower one), so a bucket holds each cell at most once; a stale copy left
    # in a higher bucket is skipped because the cell's distance no longer lies in that bucket.
    #
    # ``dist`` (float64 [H * W]) must be inf everywhere on entry; the cells given a distance are listed in
    # ``touched`` (their count is returned), so a caller can reset just those for the next search.
    # ``ring`` is int32 [3, H * W] scratch. Stops once ``n_targets`` cells flagged in ``is_target`` are
    # final (0: search everything). With a ``contour`` of H * W entries, the closed cells with a
    # non-walkable or outside 8-neighbour are listed there in closing order; returns (n_touched,
    # n_contour).
    sqrt2 = np.sqrt(2.0)
    want_contour = contour.shape[0] > 0
    fill = np.zeros(3, dtype=np.int64)
    remaining = n_targets
    dist[s] = 0.0
    touched[0] = s
    n_touched = 1
    n_contour = 0
    ring[0, 0] = s
    fill[0] = 1
    queued = 1
    b = 0
    while queued > 0:
        slot = b % 3
        j = 0
        while j < fill[slot]:  # the bucket never grows while it is read (steps land in b + 1, b + 2)
            u = ring[slot, j]
            j += 1
            queued -= 1
            d = dist[u]
            if np.int64(d) != b:  # a stale copy: the cell was final in a lower bucket
                continue
            if remaining > 0 and is_target[u]:
                remaining -= 1
                if remaining == 0:
                    return n_touched, n_contour
            m = moves[u]
            if want_contour and m != 255:
                contour[n_contour] = u
                n_contour += 1
            d1 = d + 1.0
            d2 = d + sqrt2
            # the eight steps of NEIGHBOUR_DR / NEIGHBOUR_DC written out (a loop over them, or a helper
            # function per step, made this kernel 1.3-8x slower in numba)
            if m & 1:
                v = u - w
                old = dist[v]
                if d1 < old:
                    dist[v] = d1
                    nb = np.int64(d1)
                    if old == np.inf:
                        touched[n_touched] = v
                        n_touched += 1
                    if old == np.inf or np.int64(old) != nb:
                        ns = nb % 3
                        ring[ns, fill[ns]] = v
                        fill[ns] += 1
                        queued += 1
            if m & 2:
                v = u + w
                old = dist[v]
                if d1 < old:
                    dist[v] = d1
                    nb = np.int64(d1)
                    if old == np.inf:
                        touched[n_touched] = v
                        n_touched += 1
                    if old == np.inf or np.int64(old) != nb:
                        ns = nb % 3
                        ring[ns, fill[ns]] = v
                        fill[ns] += 1
                        queued += 1
            if m & 4:
                v = u - 1
                old = dist[v]
                if d1 < old:
                    dist[v] = d1
                    nb = np.int64(d1)
                    if old == np.inf:
                        touched[n_touched] = v
                        n_touched += 1
                    if old == np.inf or np.int64(old) != nb:
                        ns = nb % 3
                        ring[ns, fill[ns]] = v
                        fill[ns] += 1
                        queued += 1
            if m & 8:
                v = u + 1
                old = dist[v]
                if d1 < old:
                    dist[v] = d1
                    nb = np.int64(d1)
                    if old == np.inf:
                        touched[n_touched] = v
                        n_touched += 1
                    if old == np.inf or np.int64(old) != nb:
                        ns = nb % 3
                        ring[ns, fill[ns]] = v
                        fill[ns] += 1
                        queued += 1
            if m & 16:
                v = u - w - 1
                old = dist[v]
                if d2 < old:
                    dist[v] = d2
                    nb = np.int64(d2)
                    if old == np.inf:
                        touched[n_touched] = v
                        n_touched += 1
                    if old == np.inf or np.int64(old) != nb:
                        ns = nb % 3
                        ring[ns, fill[ns]] = v
                        fill[ns] += 1
                        queued += 1
            if m & 32:
                v = u - w + 1
                old = dist[v]
                if d2 < old:
                    dist[v] = d2
                    nb = np.int64(d2)
                    if old == np.inf:
                        touched[n_touched] = v
                        n_touched += 1
                    if old == np.inf or np.int64(old) != nb:
                        ns = nb % 3
                        ring[ns, fill[ns]] = v
                        fill[ns] += 1
                        queued += 1
            if m & 64:
                v = u + w - 1
                old = dist[v]
                if d2 < old:
                    dist[v] = d2
                    nb = np.int64(d2)
                    if old == np.inf:
                        touched[n_touched] = v
                        n_touched += 1
                    if old == np.inf or np.int64(old) != nb:
                        ns = nb % 3
                        ring[ns, fill[ns]] = v
                        fill[ns] += 1
                        queued += 1
            if m & 128:
                v = u + w + 1
                old = dist[v]
                if d2 < old:
                    dist[v] = d2
                    nb = np.int64(d2)
                    if old == np.inf:
                        touched[n_touched] = v
                        n_touched += 1
                    if old == np.inf or np.int64(old) != nb:
                        ns = nb % 3
                        ring[ns, fill[ns]] = v
                        fill[ns] += 1
                        queued += 1
        fill[slot] = 0
        b += 1
    return n_touched, n_contour


@numba.njit(cache=True)
def _distances_between_kernel(moves, w, flat, upper):  # pragma: no cover - numba
    # one _dial_search per cell of ``flat``, each stopped once every cell of ``flat`` is final (with
    # ``upper``: every later cell of ``flat``, the lower triangle left inf); the scratch arrays are
    # allocated once and only the touched cells are reset between searches
    n_cells = moves.shape[0]
    k = flat.shape[0]
    is_target = np.zeros(n_cells, dtype=np.bool_)
    dist = np.full(n_cells, np.inf)
    ring = np.empty((3, n_cells), dtype=np.int32)
    touched = np.empty(n_cells, dtype=np.int32)
    no_contour = np.empty(0, dtype=np.int64)
    out = np.full((k, k), np.inf)
    for i in range(k):
        first = i if upper else 0
        n_targets = 0
        for j in range(first, k):
            if not is_target[flat[j]]:
                is_target[flat[j]] = True
                n_targets += 1
        n_touched, _ = _dial_search(moves, w, flat[i], is_target, n_targets, dist, ring, touched, no_contour)
        for j in range(first, k):
            out[i, j] = dist[flat[j]]
            is_target[flat[j]] = False
        for t in range(n_touched):
            dist[touched[t]] = np.inf
    return out


def _search(moves: np.ndarray, w: int, source_flat: int, with_contour: bool) -> tuple[np.ndarray, np.ndarray]:
    """One full search from the flat cell ``source_flat`` of a grid ``w`` cells wide given by its
    ``moves``: ``(dist float64 [H * W], contour int64 [K])``, the contour (with ``with_contour``, else
    empty) in closing order, which within a distance bucket is not by distance."""
    n = moves.shape[0]
    dist = np.full(n, np.inf)
    ring = np.empty((3, n), dtype=np.int32)
    touched = np.empty(n, dtype=np.int32)
    contour = np.empty(n if with_contour else 0, dtype=np.int64)
    no_targets = np.zeros(1, dtype=np.bool_)
    _, n_contour = _dial_search(moves, w, int(source_flat), no_targets, 0, dist, ring, touched, contour)
    return dist, contour[:n_contour].copy()


def geodesic_distances(
    walkable: np.ndarray, start_rc: tuple[int, int], max_start_offset_cells: int = DEFAULT_START_SEARCH_CELLS
) -> np.ndarray:
    """``float64 [H, W]``: :func:`~frontier4d.mapping.dijkstra.modified_dijkstra`'s ``dist``, bit for bit
    (the same start rule and errors), from the bucket-queue search."""
    w = checked_grid(walkable)
    src = nearest_walkable(w, start_rc, max_start_offset_cells)
    h, wd = w.shape
    return _search(move_masks(w), wd, src[0] * wd + src[1], False)[0].reshape(h, wd)


def distances_between(
    walkable: np.ndarray, cells: np.ndarray, upper: bool = False, moves: np.ndarray | None = None
) -> np.ndarray:
    """``float64 [K, K]`` geodesic distances (cells) between walkable ``cells`` (``int [K, 2]``), on the
    same graph as :func:`modified_dijkstra`, bit for bit equal to its distances; one bucket-queue search
    per cell (distances only, about 3x faster than the heap's), each stopped once every other cell is
    final. ``inf`` where no path exists. With ``upper``, only the upper triangle (``i <= j``; the rest
    ``inf``): each search stops once the cells after its own are final.

    The searches run on the bounding box of the walkable cells (plus the cells asked for): outside it
    nothing is walkable, so the graph and every distance are the same, and a search on a large, mostly
    unknown grid does not fill arrays of the whole grid. ``moves``: the grid's
    :func:`~frontier4d.mapping.dijkstra.move_masks` when the caller has them (a state's
    ``moves_window``); the box's are the same bits, since no cell beyond the box is walkable."""
    w = checked_grid(walkable)
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if moves is not None and moves.shape != (w.size,):
        raise MapError(f"moves of shape {moves.shape} for a walkable grid of {w.shape[0]}x{w.shape[1]} cells")
    box = mask_bbox(w)
    if box is not None and len(cells):
        r0 = min(box[0], int(cells[:, 0].min()))
        r1 = max(box[1], int(cells[:, 0].max()) + 1)
        c0 = min(box[2], int(cells[:, 1].min()))
        c1 = max(box[3], int(cells[:, 1].max()) + 1)
        if moves is not None:
            moves = moves.reshape(w.shape)[r0:r1, c0:c1]
        w = np.ascontiguousarray(w[r0:r1, c0:c1])
        cells = cells - np.array([r0, c0], dtype=np.int64)
    flat = (cells @ np.array([w.shape[1], 1], dtype=np.int64)).astype(np.int64)
    if len(flat) == 0:
        return np.empty((0, 0))
    moves = move_masks(w) if moves is None else np.ascontiguousarray(moves).reshape(-1)
    return _distances_between_kernel(moves, w.shape[1], np.ascontiguousarray(flat), upper)


def dial_dijkstra(
    walkable: np.ndarray, start_rc: tuple[int, int], max_start_offset_cells: int = DEFAULT_START_SEARCH_CELLS
) -> DijkstraResult:
    """:func:`~frontier4d.mapping.dijkstra.modified_dijkstra` (the same start rule and errors, the same
    distances bit for bit, the same contour cells) from the bucket-queue search: no ``parent`` (None);
    the result's ``moves`` let :meth:`~frontier4d.mapping.dijkstra.DijkstraResult.path_to` descend the
    distance field instead. The contour comes sorted by (distance, flat index), the order
    :func:`~frontier4d.mapping.build_state` puts the heap's in."""
    w = checked_grid(walkable)
    src = nearest_walkable(w, start_rc, max_start_offset_cells)
    h, wd = w.shape
    moves = move_masks(w)
    dist, contour = _search(moves, wd, src[0] * wd + src[1], True)
    contour = contour[np.lexsort((contour, dist[contour]))]
    return DijkstraResult(
        dist=dist.reshape(h, wd),
        parent=None,
        contour=contour,
        source_rc=src,
        requested_rc=(int(start_rc[0]), int(start_rc[1])),
        moves=moves,
    )


def coarse_walkable(walkable: np.ndarray, factor: int = 2) -> np.ndarray:
    """``bool [ceil(H / f), ceil(W / f)]``: a block of ``factor x factor`` cells is walkable when any of
    its cells is. Every path of the fine graph maps onto a path of blocks (consecutive cells lie in the
    same or in orthogonally adjacent blocks), so no fine connection is lost; a block graph can only
    join what the fine one separates across a band of non-walkable cells narrower than ``2 factor - 1``
    cells. A C-space inflated by at least ``factor - 1`` cells leaves no such band at an obstacle (each
    blocks a band at least ``2 (factor - 1) + 1`` cells wide); unknown cells are not inflated
    (:mod:`~frontier4d.mapping.walkable`), so a seam of unknown cells that thin between two free areas
    can be crossed."""
    w = checked_grid(walkable)
    f = int(factor)
    h, wd = w.shape
    hp, wp = -(-h // f) * f, -(-wd // f) * f
    pad = np.zeros((hp, wp), dtype=bool)
    pad[:h, :wd] = w
    rows = pad[0::f].copy()
    for i in range(1, f):
        rows |= pad[i::f]
    out = rows[:, 0::f].copy()
    for i in range(1, f):
        out |= rows[:, i::f]
    return out


def coarse_distances_between(walkable: np.ndarray, cells: np.ndarray, factor: int = 2) -> np.ndarray:
    """An approximation of :func:`distances_between` (cells of ``walkable``), ``factor`` times the
    distances between the cells' blocks on :func:`coarse_walkable`: about ``factor^2`` times fewer cells
    to search. Each distance is off by a few cells (the blocks' corners: on the robot benchmark's
    building, 270 pairs of random cells, median 0.8 cells or 0.14%, at most 4.6 cells or 1.6%), ``inf``
    where the exact one is but across a thin seam of unknown cells (:func:`coarse_walkable`); 0 on the
    diagonal; symmetric (each pair's search runs one way only, its other direction differing by
    rounding alone)."""
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    up = distances_between(coarse_walkable(walkable, factor), cells // int(factor), upper=True)
    out = np.minimum(up, up.T) * float(factor)  # one search per pair: the blocks' distances are symmetric
    np.fill_diagonal(out, 0.0)
    return out
