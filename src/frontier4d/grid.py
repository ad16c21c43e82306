"""Cell codes and grid <-> metre conversions shared by every module.

Conventions (used everywhere in frontier4d):

* Grids are 2-D numpy arrays indexed ``[row, col]``.
* Ground truth: ``uint8``, ``1`` = obstacle, ``0`` = free (``OccupancyMap.grid``).
* Belief map: ``uint8`` with the codes below (``FREE``, ``OCCUPIED``, ``UNKNOWN``).
* Metric "world" frame of a grid: ``x`` along columns, ``y`` along rows, in metres; cell ``(r, c)``
  covers ``[c*res, (c+1)*res) x [r*res, (r+1)*res)`` and its centre is ``((c+0.5)*res, (r+0.5)*res)``.
  Headings ``theta`` are radians from +x towards +y (as in PseudoSLAM, whose y axis points down the image).
* The robot-start frame (paper Fig. 1b) is the world frame moved to the start position and rotated so
  that +x is the start heading; see :mod:`frontier4d.sim.frames`.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from frontier4d.errors import ConfigError

FREE: int = 0
OCCUPIED: int = 1
UNKNOWN: int = 2


def wrap_angle(a: float) -> float:
    """An angle in radians wrapped into ``[-pi, pi)``."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def world_to_grid(x_m, y_m, resolution_m: float):
    """Metres -> (row, col) integer cell indices (floor). Works on scalars and arrays."""
    col = np.floor(np.asarray(x_m) / resolution_m).astype(np.int64)
    row = np.floor(np.asarray(y_m) / resolution_m).astype(np.int64)
    if col.ndim == 0:
        return int(row), int(col)
    return row, col


def grid_to_world(row, col, resolution_m: float):
    """(row, col) cell indices -> metres of the cell centre. Works on scalars and arrays."""
    x = (np.asarray(col, dtype=np.float64) + 0.5) * resolution_m
    y = (np.asarray(row, dtype=np.float64) + 0.5) * resolution_m
    if x.ndim == 0:
        return float(x), float(y)
    return x, y


def mask_bbox(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """``(r0, r1, c0, c1)``: the half-open bounding box of the True cells of a 2-D ``mask`` (rows
    ``r0:r1``, columns ``c0:c1``); None when no cell is True."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


@functools.lru_cache(maxsize=64)
def disc_offsets(radius_cells: float) -> tuple[np.ndarray, np.ndarray]:
    """The robot's disc in cells (the structuring element of the inflation and of the simulator's collision
    dilation): every ``(dr, dc)`` with ``dr^2 + dc^2 <= r^2``, as two int64 arrays in row-major order.

    Cached per radius (the arrays are read-only). ``radius_cells = 0`` gives the single offset (0, 0).
    """
    r = float(radius_cells)
    if not (r >= 0.0 and math.isfinite(r)):
        raise ConfigError(f"robot radius must be a finite number of cells >= 0, got {radius_cells!r}")
    k = int(math.floor(r))
    d = np.arange(-k, k + 1, dtype=np.int64)
    dr, dc = np.meshgrid(d, d, indexing="ij")
    keep = dr * dr + dc * dc <= r * r + 1e-9
    out_r = np.ascontiguousarray(dr[keep])
    out_c = np.ascontiguousarray(dc[keep])
    out_r.setflags(write=False)
    out_c.setflags(write=False)
    return out_r, out_c
