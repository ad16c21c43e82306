"""A* on the walkable grid (paper Sec. V-A: "A* algorithm is applied to find a feasible path connecting the
current robot location to the goal frontier"; Hart et al. 1968).

Same graph as the modified Dijkstra (:mod:`frontier4d.mapping.dijkstra`): walkable cells, 8-connected,
step cost 1 / sqrt(2), a diagonal step only when both orthogonal neighbours are walkable. The octile
heuristic ``h = (max(|dr|,|dc|) - min(|dr|,|dc|)) + sqrt(2) * min(|dr|,|dc|)`` is the exact distance on an
empty grid, hence admissible and consistent, so the returned path is a shortest one and its length
equals the Dijkstra distance of the goal.
"""

from __future__ import annotations

import numba
import numpy as np

from frontier4d.errors import ActionError
from frontier4d.mapping.dijkstra import NEIGHBOUR_DC, NEIGHBOUR_DR, walk_parents
from frontier4d.mapping.walkable import DEFAULT_START_SEARCH_CELLS, check_walkable, nearest_walkable


@numba.njit(cache=True)
def _astar_kernel(walk, s, g_idx, dr8, dc8):  # pragma: no cover - numba
    # Indexed binary heap on f = g + h with decrease-key (each cell at most once in the heap), written
    # inline like the Dijkstra kernel's: factored into shared njit helpers it measured ~25% slower.
    h, w = walk.shape
    n_cells = h * w
    gr = g_idx // w
    gc = g_idx - gr * w
    sqrt2 = np.sqrt(2.0)
    g = np.full(n_cells, np.inf)
    parent = np.full(n_cells, -1, dtype=np.int64)
    closed = np.zeros(n_cells, dtype=np.bool_)
    keys = np.empty(n_cells, dtype=np.float64)
    vals = np.empty(n_cells, dtype=np.int64)
    pos = np.empty(n_cells, dtype=np.int64)
    g[s] = 0.0
    sr = s // w
    a = abs(sr - gr)
    b = abs(s - sr * w - gc)
    keys[0] = (max(a, b) - min(a, b)) + sqrt2 * min(a, b)
    vals[0] = s
    pos[s] = 0
    n = 1
    while n > 0:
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
        closed[u] = True
        if u == g_idx:
            return g[u], parent
        r = u // w
        c = u - r * w
        gu = g[u]
        for k in range(8):
            rr = r + dr8[k]
            cc = c + dc8[k]
            if rr < 0 or rr >= h or cc < 0 or cc >= w or not walk[rr, cc]:
                continue
            v = rr * w + cc
            if closed[v]:
                continue
            if k >= 4:
                if not (walk[rr, c] and walk[r, cc]):
                    continue
                ng = gu + sqrt2
            else:
                ng = gu + 1.0
            if ng < g[v]:
                i = n if g[v] == np.inf else pos[v]
                if i == n:
                    n += 1
                g[v] = ng
                parent[v] = u
                a = abs(rr - gr)
                b = abs(cc - gc)
                f = ng + (max(a, b) - min(a, b)) + sqrt2 * min(a, b)
                while i > 0:
                    p = (i - 1) >> 1
                    if keys[p] <= f:
                        break
                    keys[i] = keys[p]
                    vals[i] = vals[p]
                    pos[vals[i]] = i
                    i = p
                keys[i] = f
                vals[i] = v
                pos[v] = i
    return np.inf, parent


def astar(
    walkable: np.ndarray,
    start_rc: tuple[int, int],
    goal_rc: tuple[int, int],
    max_start_offset_cells: int = DEFAULT_START_SEARCH_CELLS,
) -> tuple[np.ndarray | None, float]:
    """Shortest walkable path from ``start_rc`` to ``goal_rc``.

    Like :func:`~frontier4d.mapping.modified_dijkstra`, a non-walkable start is replaced by the nearest
    walkable cell within ``max_start_offset_cells`` (:class:`~frontier4d.errors.PoseError` if none).

    Returns:
        ``(path, length_cells)``: ``path`` is ``int64 [L, 2]`` cells from the (possibly moved) start to the
        goal, both included; ``(None, inf)`` when the goal is not walkable or not reachable.
        Raises :class:`~frontier4d.errors.ActionError` when the goal is outside the grid.
    """
    w = check_walkable(walkable)
    h, wd = w.shape
    try:
        gr, gc = int(goal_rc[0]), int(goal_rc[1])
    except (TypeError, ValueError, IndexError) as exc:
        raise ActionError(f"goal must be a (row, col) pair of integers, got {goal_rc!r}") from exc
    if not (0 <= gr < h and 0 <= gc < wd):
        raise ActionError(f"goal cell {(gr, gc)} is outside the {h}x{wd} grid")
    sr, sc = nearest_walkable(w, start_rc, max_start_offset_cells)
    if not w[gr, gc]:
        return None, float("inf")
    length, parent = _astar_kernel(w, sr * wd + sc, gr * wd + gc, NEIGHBOUR_DR, NEIGHBOUR_DC)
    if not np.isfinite(length):
        return None, float("inf")
    return walk_parents(parent, gr * wd + gc, wd), float(length)


def path_length_cells(path: np.ndarray) -> float:
    """Length of a cell path (1 per orthogonal step, sqrt(2) per diagonal step)."""
    p = np.asarray(path)
    if p.shape[0] < 2:
        return 0.0
    steps = np.abs(np.diff(p, axis=0)).sum(axis=1)
    return float((steps == 1).sum() + np.sqrt(2.0) * (steps == 2).sum())
