"""Exact grid ray traversal (Amanatides-Woo DDA), the numba laser kernel and grid helpers.

Everything here works in *cell units*: a point ``(u, v)`` is ``(x / res, y / res)`` (``u`` along columns,
``v`` along rows, see :mod:`frontier4d.grid`), so cell ``(r, c)`` covers ``[c, c+1) x [r, r+1)``.

Ray traversal (:func:`trace_ray`) visits *every* cell the ray passes through, in order, each with the
distance ``t`` (cells) at which the ray enters it (``0`` for the start cell). When the ray passes
(within ``CORNER_EPS``) exactly through a cell corner it steps diagonally; if the two cells that share
that corner with the current cell are both obstacles, the ray is blocked at the corner (a diagonal wall
of corner-touching cells is opaque). A corner with only one obstacle side is grazed, not blocked.

Traversal outcome codes (``kind``):

* ``RAY_FREE`` (0): reached ``max_t`` without meeting an obstacle;
* ``RAY_HIT`` (1): entered an obstacle cell (the hit cell) at ``t_hit``;
* ``RAY_CORNER`` (2): blocked by two diagonal obstacle cells at a corner (both are hit cells);
* ``RAY_OUT`` (3): left the grid (never happens on the simulator's padded grid).

Laser semantics (paper Sec. V-A, PseudoSLAM-like; :func:`scan_numba`, identical to
:func:`frontier4d.sim.sim_reference.scan_numpy`):

* true range = ``t_hit`` when an obstacle is met within ``max_t`` (the laser range), else ``max_t``;
* measured range = true range + noise (the noise vector, in cells, is drawn by the caller);
* every visited (ground-truth free) cell entered at ``t < measured`` becomes ``FREE``: a short noisy
  reading leaves the far end of the beam unknown, a long one never passes the obstacle (the traversal
  stopped there);
* the hit cell(s) become ``OCCUPIED`` whenever the beam met an obstacle within range, whatever the noise
  (so the belief never contains a wrong obstacle, and ``FREE`` is only ever written on free cells).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from frontier4d.grid import FREE, OCCUPIED, UNKNOWN, disc_offsets

CORNER_EPS: float = 1e-9
"""Two crossing distances closer than this (cells) count as passing exactly through a corner."""

DIR_EPS: float = 1e-12
"""Direction components smaller than this in magnitude are treated as exactly 0 (the ray then never
crosses that axis' grid lines; 1 / d would overflow for subnormal components)."""

RAY_FREE, RAY_HIT, RAY_CORNER, RAY_OUT = 0, 1, 2, 3


def ray_capacity(max_t: float) -> int:
    """Upper bound on the number of cells a ray of length ``max_t`` (cells) can enter (<= sqrt(2) L + 3)."""
    return int(math.ceil(1.5 * max_t)) + 4


@numba.njit(cache=True, inline="always")
def _dda_init(u0, v0, dx, dy):
    cx = int(math.floor(u0))
    cy = int(math.floor(v0))
    if abs(dx) < DIR_EPS:
        dx = 0.0
    if abs(dy) < DIR_EPS:
        dy = 0.0
    if dx > 0:
        sx = 1
        tdx = 1.0 / dx
        tmx = (cx + 1 - u0) * tdx
    elif dx < 0:
        sx = -1
        tdx = -1.0 / dx
        tmx = (u0 - cx) * tdx
    else:
        sx = 0
        tdx = np.inf
        tmx = np.inf
    if dy > 0:
        sy = 1
        tdy = 1.0 / dy
        tmy = (cy + 1 - v0) * tdy
    elif dy < 0:
        sy = -1
        tdy = -1.0 / dy
        tmy = (v0 - cy) * tdy
    else:
        sy = 0
        tdy = np.inf
        tmy = np.inf
    return cx, cy, sx, sy, tdx, tdy, tmx, tmy


@numba.njit(cache=True)
def trace_ray(grid, u0, v0, dx, dy, max_t, buf_r, buf_c, buf_t):
    """Walk the ray ``(u0, v0) + t (dx, dy)``, ``0 <= t <= max_t`` (cells, unit direction) over ``grid``
    (non-zero = obstacle), writing the free cells entered into ``buf_r/buf_c/buf_t`` (row, col, entry t).

    Returns ``(n_visited, kind, t_hit, r1, c1, r2, c2)``; ``(r1, c1)`` is the hit cell for ``RAY_HIT`` and
    ``RAY_CORNER``, ``(r2, c2)`` the second corner cell for ``RAY_CORNER`` (else ``-1``).
    """
    h, w = grid.shape
    cap = buf_r.shape[0]
    cx, cy, sx, sy, tdx, tdy, tmx, tmy = _dda_init(u0, v0, dx, dy)
    t = 0.0
    n = 0
    while True:
        if cx < 0 or cx >= w or cy < 0 or cy >= h:
            return n, RAY_OUT, t, -1, -1, -1, -1
        if grid[cy, cx] != 0:
            return n, RAY_HIT, t, cy, cx, -1, -1
        buf_r[n] = cy
        buf_c[n] = cx
        buf_t[n] = t
        n += 1
        if n >= cap:
            return n, RAY_FREE, max_t, -1, -1, -1, -1
        corner = abs(tmx - tmy) <= CORNER_EPS
        if corner:
            tn = tmx if tmx < tmy else tmy
            nx = cx + sx
            ny = cy + sy
        elif tmx < tmy:
            tn = tmx
            nx = cx + sx
            ny = cy
        else:
            tn = tmy
            nx = cx
            ny = cy + sy
        if tn > max_t:
            return n, RAY_FREE, max_t, -1, -1, -1, -1
        if corner:
            if 0 <= nx < w and 0 <= ny < h and grid[cy, nx] != 0 and grid[ny, cx] != 0:
                return n, RAY_CORNER, tn, cy, nx, ny, cx
            tmx += tdx
            tmy += tdy
        elif nx != cx:
            tmx += tdx
        else:
            tmy += tdy
        cx = nx
        cy = ny
        t = tn


@numba.njit(cache=True)
def scan_numba(gt, belief, reachable, u0, v0, cos_a, sin_a, noise, max_t, out_range, out_hit):
    """One laser scan from ``(u0, v0)`` (cells): beams along ``(cos_a[i], sin_a[i])``, range ``max_t``
    cells, additive range noise ``noise[i]`` cells. Updates ``belief`` in place (module docstring rules).

    Writes the measured range (cells) and whether the beam hit an obstacle to ``out_range`` / ``out_hit``.
    Returns ``(new_free, new_occupied, new_free_reachable)``: cells that went from ``UNKNOWN`` to ``FREE``
    / ``OCCUPIED``, and the new ``FREE`` cells inside the ``reachable`` mask.
    """
    cap = int(math.ceil(1.5 * max_t)) + 4
    buf_r = np.empty(cap, np.int64)
    buf_c = np.empty(cap, np.int64)
    buf_t = np.empty(cap, np.float64)
    new_free = 0
    new_occ = 0
    new_reach = 0
    for i in range(cos_a.shape[0]):
        n, kind, t_hit, r1, c1, r2, c2 = trace_ray(gt, u0, v0, cos_a[i], sin_a[i], max_t, buf_r, buf_c, buf_t)
        hit = kind == RAY_HIT or kind == RAY_CORNER
        true = t_hit if hit else max_t
        meas = true + noise[i]
        out_range[i] = meas
        out_hit[i] = hit
        for k in range(n):
            if not buf_t[k] < meas:
                break
            r = buf_r[k]
            c = buf_c[k]
            if belief[r, c] == UNKNOWN:
                new_free += 1
                if reachable[r, c]:
                    new_reach += 1
            belief[r, c] = FREE
        if hit:
            if belief[r1, c1] == UNKNOWN:
                new_occ += 1
            belief[r1, c1] = OCCUPIED
            if kind == RAY_CORNER:
                if belief[r2, c2] == UNKNOWN:
                    new_occ += 1
                belief[r2, c2] = OCCUPIED
    return new_free, new_occ, new_reach


@numba.njit(cache=True)
def segment_blocked_numba(obstacle, u0, v0, dx, dy, length):
    """True when the segment ``(u0, v0) + t (dx, dy)``, ``0 <= t <= length`` (cells) enters a cell that is
    non-zero in ``obstacle``, is blocked at a diagonal corner, or leaves the grid (the swept-path check)."""
    cap = int(math.ceil(1.5 * length)) + 4
    buf_r = np.empty(cap, np.int64)
    buf_c = np.empty(cap, np.int64)
    buf_t = np.empty(cap, np.float64)
    kind = trace_ray(obstacle, u0, v0, dx, dy, length, buf_r, buf_c, buf_t)[1]
    return kind != RAY_FREE


@numba.njit(cache=True)
def label_components(free):
    """Connected components of the ``free`` (bool) cells: 8-connectivity in which a diagonal step is
    allowed unless both cells sharing that corner are not free (no corner cutting between two blocked
    cells; the same rule the rays and the robot follow). Returns ``(labels int32 [H, W] (-1 = not free),
    sizes int64 [n_components])``."""
    h, w = free.shape
    labels = np.full((h, w), -1, np.int32)
    queue = np.empty(h * w, np.int64)
    sizes_buf = np.empty(h * w + 1, np.int64)
    n_lab = 0
    for r0 in range(h):
        for c0 in range(w):
            if not free[r0, c0] or labels[r0, c0] >= 0:
                continue
            labels[r0, c0] = n_lab
            head = 0
            tail = 1
            queue[0] = r0 * w + c0
            while head < tail:
                p = queue[head]
                head += 1
                r = p // w
                c = p - r * w
                for dr in range(-1, 2):
                    for dc in range(-1, 2):
                        if dr == 0 and dc == 0:
                            continue
                        rr = r + dr
                        cc = c + dc
                        if rr < 0 or rr >= h or cc < 0 or cc >= w:
                            continue
                        if not free[rr, cc] or labels[rr, cc] >= 0:
                            continue
                        if dr != 0 and dc != 0 and not free[r, cc] and not free[rr, c]:
                            continue
                        labels[rr, cc] = n_lab
                        queue[tail] = rr * w + cc
                        tail += 1
            sizes_buf[n_lab] = tail
            n_lab += 1
    return labels, sizes_buf[:n_lab].copy()


def dilate_disc(mask: np.ndarray, radius_cells: float) -> np.ndarray:
    """Binary dilation of ``mask`` by the disc of :func:`disc_offsets` (cells outside count as clear).

    Used for the configuration-space obstacle mask: a cell is C-space-blocked when an obstacle cell centre
    lies within ``robot_radius`` of its centre.
    """
    mask = np.asarray(mask, dtype=bool)
    k = int(math.floor(radius_cells))
    h, w = mask.shape
    padded = np.zeros((h + 2 * k, w + 2 * k), dtype=bool)
    padded[k : k + h, k : k + w] = mask
    out = np.zeros_like(mask)
    for dr, dc in zip(*disc_offsets(radius_cells), strict=True):
        out |= padded[k + dr : k + dr + h, k + dc : k + dc + w]
    return out
