"""The plain vectorised-numpy laser: the reference the numba kernels are tested and benchmarked against.

All beams advance together, one DDA step per iteration, with numpy array operations (no Python loop over
beams or cells; the loop runs over the at most ``ray_capacity(range)`` traversal steps). It performs the
same floating-point operations in the same order as :func:`frontier4d.sim.raycast.trace_ray`, so for the
same inputs and noise vector both give bit-identical belief maps, ranges and counts.
"""

from __future__ import annotations

import numpy as np

from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.sim.raycast import CORNER_EPS, DIR_EPS, RAY_CORNER, RAY_FREE, RAY_HIT, RAY_OUT, ray_capacity


def trace_rays_numpy(grid: np.ndarray, u0: float, v0: float, dx: np.ndarray, dy: np.ndarray, max_t: float):
    """Vectorised :func:`~frontier4d.sim.raycast.trace_ray` for many beams from one origin.

    Returns ``(vis_r, vis_c, vis_t, kind, t_hit, r1, c1, r2, c2)``: ``vis_*`` are ``[n_beams, cap]`` with
    ``vis_t = inf`` where a beam visited no further cell; the rest are per beam.
    """
    dx = np.asarray(dx, dtype=np.float64)
    dy = np.asarray(dy, dtype=np.float64)
    dx = np.where(np.abs(dx) < DIR_EPS, 0.0, dx)
    dy = np.where(np.abs(dy) < DIR_EPS, 0.0, dy)
    n = dx.shape[0]
    h, w = grid.shape
    cap = ray_capacity(max_t)
    cx = np.full(n, int(np.floor(u0)), dtype=np.int64)
    cy = np.full(n, int(np.floor(v0)), dtype=np.int64)
    sx = np.sign(dx).astype(np.int64)
    sy = np.sign(dy).astype(np.int64)
    with np.errstate(divide="ignore", invalid="ignore"):
        tdx = np.where(dx != 0, 1.0 / np.abs(dx), np.inf)
        tdy = np.where(dy != 0, 1.0 / np.abs(dy), np.inf)
        tmx = np.where(dx > 0, (cx + 1 - u0) * tdx, np.where(dx < 0, (u0 - cx) * tdx, np.inf))
        tmy = np.where(dy > 0, (cy + 1 - v0) * tdy, np.where(dy < 0, (v0 - cy) * tdy, np.inf))
    t = np.zeros(n)
    kind = np.full(n, RAY_FREE, dtype=np.int64)
    t_hit = np.full(n, float(max_t))
    r1 = np.full(n, -1, dtype=np.int64)
    c1 = np.full(n, -1, dtype=np.int64)
    r2 = np.full(n, -1, dtype=np.int64)
    c2 = np.full(n, -1, dtype=np.int64)
    vis_r = np.zeros((n, cap), dtype=np.int64)
    vis_c = np.zeros((n, cap), dtype=np.int64)
    vis_t = np.full((n, cap), np.inf)
    active = np.ones(n, dtype=bool)
    for k in range(cap):
        if not active.any():
            break
        out = active & ((cx < 0) | (cx >= w) | (cy < 0) | (cy >= h))
        kind[out] = RAY_OUT
        t_hit[out] = t[out]
        active &= ~out
        occ = np.zeros(n, dtype=bool)
        occ[active] = grid[cy[active], cx[active]] != 0
        kind[occ] = RAY_HIT
        t_hit[occ] = t[occ]
        r1[occ] = cy[occ]
        c1[occ] = cx[occ]
        active &= ~occ
        vis_r[:, k] = cy
        vis_c[:, k] = cx
        vis_t[active, k] = t[active]
        corner = np.abs(tmx - tmy) <= CORNER_EPS
        xfirst = ~corner & (tmx < tmy)
        yfirst = ~corner & ~xfirst
        tn = np.where(corner, np.minimum(tmx, tmy), np.where(xfirst, tmx, tmy))
        active &= ~(tn > max_t)
        movex = corner | xfirst
        movey = corner | yfirst
        nx = np.where(movex, cx + sx, cx)
        ny = np.where(movey, cy + sy, cy)
        cb = corner & active & (nx >= 0) & (nx < w) & (ny >= 0) & (ny < h)
        idx = np.flatnonzero(cb)
        blocked = (grid[cy[idx], nx[idx]] != 0) & (grid[ny[idx], cx[idx]] != 0)
        idx = idx[blocked]
        kind[idx] = RAY_CORNER
        t_hit[idx] = tn[idx]
        r1[idx] = cy[idx]
        c1[idx] = nx[idx]
        r2[idx] = ny[idx]
        c2[idx] = cx[idx]
        active[idx] = False
        tmx = np.where(active & movex, tmx + tdx, tmx)
        tmy = np.where(active & movey, tmy + tdy, tmy)
        cx = np.where(active, nx, cx)
        cy = np.where(active, ny, cy)
        t = np.where(active, tn, t)
    return vis_r, vis_c, vis_t, kind, t_hit, r1, c1, r2, c2


def scan_numpy(gt, belief, reachable, u0, v0, cos_a, sin_a, noise, max_t, out_range, out_hit):
    """Same contract as :func:`frontier4d.sim.raycast.scan_numba` (updates ``belief`` in place and returns
    ``(new_free, new_occupied, new_free_reachable)``)."""
    vis_r, vis_c, vis_t, kind, t_hit, r1, c1, r2, c2 = trace_rays_numpy(gt, u0, v0, cos_a, sin_a, max_t)
    hit = (kind == RAY_HIT) | (kind == RAY_CORNER)
    true = np.where(hit, t_hit, max_t)
    meas = true + np.asarray(noise, dtype=np.float64)
    out_range[:] = meas
    out_hit[:] = hit
    w = belief.shape[1]
    flat = belief.reshape(-1)
    free_sel = vis_t < meas[:, None]
    free_idx = np.unique(vis_r[free_sel] * w + vis_c[free_sel])
    new_free_idx = free_idx[flat[free_idx] == UNKNOWN]
    flat[free_idx] = FREE
    occ_idx = np.concatenate([r1[hit] * w + c1[hit], r2[kind == RAY_CORNER] * w + c2[kind == RAY_CORNER]])
    occ_idx = np.unique(occ_idx)
    new_occ = int((flat[occ_idx] == UNKNOWN).sum())
    flat[occ_idx] = OCCUPIED
    new_reach = int(np.asarray(reachable).reshape(-1)[new_free_idx].sum())
    return int(new_free_idx.size), new_occ, new_reach


def segment_blocked_numpy(obstacle, u0, v0, dx, dy, length) -> bool:
    """Same contract as :func:`frontier4d.sim.raycast.segment_blocked_numba` (a one-beam trace)."""
    kind = trace_rays_numpy(obstacle, u0, v0, np.array([dx]), np.array([dy]), length)[3]
    return bool(kind[0] != RAY_FREE)
