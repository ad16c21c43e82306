"""Recover a HouseExpo outline polygon from a raster render (boundary tracing + simplification).

The 100 px/m HouseExpo PNGs (``png_100ppm``) are pseudoSLAM renders of one outer polygon. To rebuild the
16 px/m map the simulator uses (paper Sec. V-A), :func:`trace_outer_boundary` walks the outer boundary of the
free region (Moore-neighbour tracing, 8-connected, clockwise in image coordinates),
:func:`drop_collinear` keeps only the corners of the pixel chain (:func:`simplify_closed` adds optional
Douglas-Peucker), and the vertices are mapped back to metres and re-rasterised by
:func:`frontier4d.maps.raster.rasterize_houseexpo`.
"""

from __future__ import annotations

import numba
import numpy as np

# clockwise in image coordinates (row down): W, NW, N, NE, E, SE, S, SW as (drow, dcol)
_DR = np.array([0, -1, -1, -1, 0, 1, 1, 1], dtype=np.int64)
_DC = np.array([-1, -1, 0, 1, 1, 1, 0, -1], dtype=np.int64)


@numba.njit(cache=True)
def _dir_index(dr: int, dc: int) -> int:
    for k in range(8):
        if _DR[k] == dr and _DC[k] == dc:
            return k
    return -1


@numba.njit(cache=True)
def _moore_trace(mask: np.ndarray, r0: int, c0: int) -> np.ndarray:
    h, w = mask.shape
    cap = 1024
    out = np.empty((cap, 2), np.int64)
    n = 0
    r, c = r0, c0
    b = 0  # backtrack direction: the west neighbour of the raster-first pixel is background
    first_state = (-1, -1, -1)
    while True:
        if n == cap:
            cap *= 2
            tmp = np.empty((cap, 2), np.int64)
            tmp[:n] = out[:n]
            out = tmp
        out[n, 0] = r
        out[n, 1] = c
        n += 1
        found = -1
        for k in range(1, 9):
            d = (b + k) % 8
            rr = r + _DR[d]
            cc = c + _DC[d]
            if 0 <= rr < h and 0 <= cc < w and mask[rr, cc]:
                found = d
                break
        if found < 0:  # isolated pixel
            break
        dprev = (found + 7) % 8
        br = r + _DR[dprev]
        bc = c + _DC[dprev]
        nr = r + _DR[found]
        nc = c + _DC[found]
        b = _dir_index(br - nr, bc - nc)
        state = (r, c, found)
        if first_state[0] < 0:
            first_state = state
        elif state == first_state:
            n -= 1  # the start pixel was appended twice
            break
        r, c = nr, nc
    return out[:n]


def trace_outer_boundary(mask: np.ndarray) -> np.ndarray:
    """Outer boundary of the 8-connected component of ``mask`` holding its raster-first True pixel.

    Returns:
        ``int [L, 2]`` of ``(row, col)`` boundary pixels in clockwise order (image coordinates), without
        repeating the first pixel; pixels on 1-px necks appear once per visit.
    """
    m = np.ascontiguousarray(np.asarray(mask, dtype=bool))
    idx = np.flatnonzero(m)
    if idx.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    r0, c0 = divmod(int(idx[0]), m.shape[1])
    return _moore_trace(m, r0, c0)


def drop_collinear(pts: np.ndarray) -> np.ndarray:
    """Drop the interior points of straight runs of a closed chain (reversals and turns are kept)."""
    if len(pts) < 3:
        return pts
    prev = np.roll(pts, 1, axis=0)
    nxt = np.roll(pts, -1, axis=0)
    d1 = pts - prev
    d2 = nxt - pts
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    dot = (d1 * d2).sum(axis=1)
    keep = ~((cross == 0) & (dot > 0))
    return pts[keep]


def _douglas_peucker(pts: np.ndarray, tol: float) -> np.ndarray:
    """Open-polyline Douglas-Peucker keeping both end points (iterative, stack based)."""
    n = len(pts)
    if n < 3:
        return pts
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    p = pts.astype(np.float64)
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, b = p[i], p[j]
        seg = p[i + 1 : j]
        ab = b - a
        L = float(np.hypot(*ab))
        if L == 0.0:
            d = np.hypot(*(seg - a).T)
        else:
            d = np.abs(ab[0] * (seg[:, 1] - a[1]) - ab[1] * (seg[:, 0] - a[0])) / L
        k = int(np.argmax(d))
        if d[k] > tol:
            m = i + 1 + k
            keep[m] = True
            stack.append((i, m))
            stack.append((m, j))
    return pts[keep]


def simplify_closed(pts: np.ndarray, tol: float = 1.0) -> np.ndarray:
    """Simplify a closed pixel chain: drop collinear runs, then Douglas-Peucker with tolerance ``tol``.

    The ring is cut at its first point and at the point farthest from it, and each half is simplified.
    """
    pts = drop_collinear(np.asarray(pts))
    n = len(pts)
    if n < 4:
        return pts
    far = int(np.argmax(np.hypot(*(pts - pts[0]).T.astype(np.float64))))
    if far == 0:
        return pts[:1]
    a = _douglas_peucker(pts[: far + 1], tol)
    b = _douglas_peucker(np.concatenate([pts[far:], pts[:1]]), tol)
    return np.concatenate([a[:-1], b[:-1]])
