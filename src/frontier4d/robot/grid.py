"""A robot's occupancy grid (``nav_msgs/OccupancyGrid`` semantics) -> the belief grid a policy reads.

An OccupancyGrid is ``int8 [H, W]``, row-major from its origin, row 0 at the lowest y (y up, REP 103):
``-1`` unknown, ``0..100`` occupancy. Cell ``(r, c)`` covers the grid-frame square
``[c * res, (c + 1) * res) x [r * res, (r + 1) * res)`` and the grid frame is the map frame moved to the
``origin`` pose ``(x, y, yaw)`` (the corner of cell (0, 0)). That is the library's own grid convention
(:mod:`frontier4d.grid`: x along columns, y along rows), so no row is flipped anywhere.

:func:`classify` reads the occupancy with the thresholds (``<= free_thresh`` free, ``>= occupied_thresh``
occupied, the rest and ``-1`` unknown); :func:`resample_grid` brings the three classes to the policy's
resolution (the simulator's 1/16 m) conservatively: a policy cell is ``OCCUPIED`` when any source cell it
overlaps is occupied, ``FREE`` when none is and more of them are free than unknown, else ``UNKNOWN``.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from frontier4d.errors import ConfigError, MapError
from frontier4d.grid import UNKNOWN
from frontier4d.occupancy import GridGeometry, classify

__all__ = [  # GridGeometry and classify live in frontier4d.occupancy (shared with viz); importable here too
    "GridGeometry",
    "check_finite",
    "check_grid",
    "check_thresholds",
    "classify",
    "count_cells",
    "resample_belief",
    "resample_grid",
]


def check_grid(grid: object, where: str = "grid") -> np.ndarray:
    """``grid`` as a 2-D integer array of OccupancyGrid values (-1, 0..100); MapError otherwise."""
    if not isinstance(grid, np.ndarray):
        raise MapError(
            f"{where} must be a numpy array (int8, OccupancyGrid values), got {type(grid).__name__}"
        )
    if grid.ndim != 2 or grid.shape[0] < 1 or grid.shape[1] < 1:
        raise MapError(f"{where} must be a non-empty 2-D array (H, W), got shape {grid.shape}")
    if grid.dtype.kind not in "iu":
        raise MapError(
            f"{where} must hold integers (int8: -1 unknown, 0..100 occupancy), got dtype {grid.dtype}"
        )
    lo, hi = int(grid.min()), int(grid.max())
    if lo < -1 or hi > 100:
        raise MapError(f"{where} holds values outside -1..100 (OccupancyGrid): min {lo}, max {hi}")
    return grid


def check_thresholds(free_thresh: int, occupied_thresh: int) -> None:
    """ConfigError unless ``0 <= free_thresh < occupied_thresh <= 100`` (integers)."""
    for name, v in (("free_thresh", free_thresh), ("occupied_thresh", occupied_thresh)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= v <= 100:
            raise ConfigError(f"{name} must be an integer occupancy in 0..100, got {v!r}")
    if not free_thresh < occupied_thresh:
        raise ConfigError(f"free_thresh ({free_thresh}) must be below occupied_thresh ({occupied_thresh})")


def check_finite(name: str, values: object, n: int) -> tuple[float, ...]:
    """``values`` as ``n`` finite floats; ``ConfigError`` naming ``name`` otherwise."""
    try:
        out = tuple(float(v) for v in values)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be {n} numbers, got {values!r}") from None
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise ConfigError(f"{name} must be {n} finite numbers, got {values!r}")
    return out


SPAN_EPS = 1e-4
"""Fraction of a source cell below which an overlap is rounding, not an overlap (:func:`_spans`)."""


def _spans(n_out: int, n_in: int, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """For each of ``n_out`` target cells along an axis, the half-open range ``[lo, hi)`` of the ``n_in``
    source cells it overlaps (``scale`` = target size / source size). Overlaps under :data:`SPAN_EPS` of
    a source cell do not count, so a resolution rounded to float32 (as ``nav_msgs/MapMetaData`` carries
    it: 0.05 is 0.0500000007) gives the spans of the exact one."""
    eps = SPAN_EPS
    i = np.arange(n_out, dtype=np.float64)
    lo = np.clip(np.floor(i * scale + eps).astype(np.int64), 0, n_in - 1)
    hi = np.clip(np.ceil((i + 1) * scale - eps).astype(np.int64), 1, n_in)
    return lo, np.maximum(hi, lo + 1)


@numba.njit(cache=True)
def _resample_kernel(grid, rlo, rhi, clo, chi, free_t, occ_t, pad, box, out):  # pragma: no cover - numba
    """Belief codes of the target cells ``box`` = ``(i0, i1, j0, j1)`` from the OccupancyGrid values of
    their source spans (see :func:`resample_grid`), written into ``out`` offset by ``pad``. Two passes:
    each target row's source rows are first merged column by column (any occupied, how many free), then
    each target cell reads its source columns of that merged row."""
    c_lo, c_hi = clo[box[2]], chi[box[3] - 1]
    occ_row = np.zeros(c_hi - c_lo, dtype=np.bool_)
    free_row = np.zeros(c_hi - c_lo, dtype=np.int64)
    for i in range(box[0], box[1]):
        occ_row[:] = False
        free_row[:] = 0
        for r in range(rlo[i], rhi[i]):
            for c in range(c_lo, c_hi):
                v = grid[r, c]
                if v >= occ_t:
                    occ_row[c - c_lo] = True
                elif v >= 0 and v <= free_t:
                    free_row[c - c_lo] += 1
        n_rows = rhi[i] - rlo[i]
        for j in range(box[2], box[3]):
            occ = False
            n_free = 0
            for c in range(clo[j] - c_lo, chi[j] - c_lo):
                occ |= occ_row[c]
                n_free += free_row[c]
            if occ:
                out[i + pad, j + pad] = 1  # OCCUPIED
            elif 2 * n_free > n_rows * (chi[j] - clo[j]):
                out[i + pad, j + pad] = 0  # FREE
    return out


@numba.njit(cache=True)
def _count_kernel(grid, free_t, occ_t):  # pragma: no cover - numba
    """(free cells, occupied cells, r0, r1, c0, c1): the counts and the half-open box of the cells that
    are free or occupied (r0 = r1 = 0 when there is none)."""
    n_free = 0
    n_occ = 0
    h, w = grid.shape
    r0, r1, c0, c1 = h, 0, w, 0
    for r in range(h):
        for c in range(w):
            v = grid[r, c]
            if v >= occ_t:
                n_occ += 1
            elif v >= 0 and v <= free_t:
                n_free += 1
            else:
                continue
            r0 = min(r0, r)
            r1 = max(r1, r + 1)
            c0 = min(c0, c)
            c1 = max(c1, c + 1)
    if r1 == 0:
        r0 = c0 = 0
    return n_free, n_occ, r0, r1, c0, c1


def count_cells(grid: np.ndarray, free_thresh: int, occupied_thresh: int) -> tuple[int, int]:
    """(free cells, occupied cells) of an OccupancyGrid array (one pass)."""
    return tuple(
        int(v) for v in _count_kernel(_kernel_grid(grid), int(free_thresh), int(occupied_thresh))[:2]
    )


def _kernel_grid(grid: np.ndarray) -> np.ndarray:
    g = np.ascontiguousarray(grid)
    return g if g.dtype == np.int8 else g.astype(np.int16)


def resample_grid(
    grid: np.ndarray,
    src_res_m: float,
    dst_res_m: float,
    free_thresh: int,
    occupied_thresh: int,
    pad_cells: int = 0,
    with_counts: bool = False,
) -> Any:
    """Belief codes ``uint8 [H', W']`` at ``dst_res_m`` of an OccupancyGrid array at ``src_res_m``;
    ``H' = ceil(H * src / dst)`` (the last row / column may reach past the grid), plus a ring of
    ``pad_cells`` ``UNKNOWN`` cells on every side (so a free cell on the grid's edge is a frontier: the
    world goes on beyond it). Target cell ``(i, j)`` (before the padding) covers grid-frame metres
    ``[j * dst, (j + 1) * dst) x [i * dst, (i + 1) * dst)``; it is ``OCCUPIED`` when any source cell it
    overlaps is occupied (``>= occupied_thresh``), ``FREE`` when none is and more are free
    (``0 .. free_thresh``) than not, else ``UNKNOWN``. With ``with_counts``: ``(belief, free cells,
    occupied cells)`` of the source grid. Numba: one pass over the grid, then one over the target cells
    within the box of its known cells."""
    h, w = grid.shape
    scale = dst_res_m / src_res_m
    if math.isclose(scale, 1.0, rel_tol=1e-6):
        oh, ow = h, w
        rows = (np.arange(h), np.arange(1, h + 1))
        cols = (np.arange(w), np.arange(1, w + 1))
    else:
        oh = max(1, math.ceil(h / scale - SPAN_EPS))
        ow = max(1, math.ceil(w / scale - SPAN_EPS))
        rows, cols = _spans(oh, h, scale), _spans(ow, w, scale)
    out = np.full((oh + 2 * pad_cells, ow + 2 * pad_cells), UNKNOWN, dtype=np.uint8)
    g = _kernel_grid(grid)
    n_free, n_occ, r0, r1, c0, c1 = _count_kernel(g, int(free_thresh), int(occupied_thresh))
    counts = (int(n_free), int(n_occ))
    if r1 == 0:  # nothing known: every cell stays unknown
        return (out, *counts) if with_counts else out
    # only the target cells whose spans reach a known source cell can be other than unknown
    box = np.array(
        [
            np.searchsorted(rows[1], r0, side="right"),
            np.searchsorted(rows[0], r1, side="left"),
            np.searchsorted(cols[1], c0, side="right"),
            np.searchsorted(cols[0], c1, side="left"),
        ],
        dtype=np.int64,
    )
    _resample_kernel(
        g,
        rows[0],
        rows[1],
        cols[0],
        cols[1],
        int(free_thresh),
        int(occupied_thresh),
        int(pad_cells),
        box,
        out,
    )
    return (out, *counts) if with_counts else out


def resample_belief(
    occupied: np.ndarray, free: np.ndarray, src_res_m: float, dst_res_m: float, pad_cells: int = 0
) -> np.ndarray:
    """:func:`resample_grid` of a grid given by its ``occupied`` / ``free`` masks."""
    grid = np.full(occupied.shape, -1, dtype=np.int8)
    grid[free] = 0
    grid[occupied] = 100
    return resample_grid(grid, src_res_m, dst_res_m, 0, 100, pad_cells)
