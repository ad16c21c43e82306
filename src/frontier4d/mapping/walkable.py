"""The walkable (configuration-space) map of a belief grid (paper Sec. IV-B: "only points in the free
space of map M_t are walkable", here made robot-sized so every distance is one the robot can drive).

A cell is *walkable* when

* it is ``FREE`` in the belief map, and
* no belief-``OCCUPIED`` cell has its centre within ``robot_radius_cells`` of the cell's centre
  (centre-to-centre Euclidean distance ``<= robot_radius_cells``).

``UNKNOWN`` cells are not walkable themselves, but they are not obstacles for the inflation test.
Cells outside the grid are not obstacles for the inflation test either (the simulator pads every map
with an obstacle ring, so in practice the border is always belief-OCCUPIED once seen).
"""

from __future__ import annotations

import numba
import numpy as np

from frontier4d.errors import MapError, PoseError
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN, disc_offsets

#: How far (in cells, Chebyshev) :func:`nearest_walkable` looks for a walkable start cell when the
#: robot's own cell is not walkable (laser noise or the inflation can put the robot "inside" C-space
#: obstacles by a cell or two).
DEFAULT_START_SEARCH_CELLS: int = 4


def check_belief(belief: np.ndarray, what: str = "belief map") -> np.ndarray:
    """Validate a belief grid (2-D, codes FREE/OCCUPIED/UNKNOWN); return it as C-contiguous uint8."""
    b = np.asarray(belief)
    if b.ndim != 2 or b.shape[0] < 1 or b.shape[1] < 1:
        raise MapError(f"{what} must be a non-empty 2-D array, got shape {b.shape}")
    if b.dtype == np.bool_ or not np.issubdtype(b.dtype, np.integer):
        raise MapError(f"{what} must hold integer cell codes (FREE=0, OCCUPIED=1, UNKNOWN=2), got {b.dtype}")
    if b.dtype != np.uint8:
        if b.min() < 0 or b.max() > UNKNOWN:
            raise MapError(f"{what} holds codes outside FREE=0 / OCCUPIED=1 / UNKNOWN=2")
        b = b.astype(np.uint8)
    elif b.max() > UNKNOWN:
        raise MapError(f"{what} holds codes outside FREE=0 / OCCUPIED=1 / UNKNOWN=2")
    return np.ascontiguousarray(b)


def check_walkable(walkable: np.ndarray) -> np.ndarray:
    """Validate a walkable grid (2-D) and return it as a C-contiguous bool array."""
    w = np.asarray(walkable)
    if w.ndim != 2 or w.shape[0] < 1 or w.shape[1] < 1:
        raise MapError(f"walkable map must be a non-empty 2-D array, got shape {w.shape}")
    if w.dtype != np.bool_:
        w = w != 0
    return np.ascontiguousarray(w)


@numba.njit(cache=True)
def _walkable_kernel(belief, offs_r, offs_c, free_code, occ_code):  # pragma: no cover - numba
    h, w = belief.shape
    out = np.empty((h, w), dtype=np.bool_)
    for r in range(h):
        for c in range(w):
            out[r, c] = belief[r, c] == free_code
    n_off = offs_r.shape[0]
    for r in range(h):
        for c in range(w):
            if belief[r, c] != occ_code:
                continue
            for k in range(n_off):
                rr = r + offs_r[k]
                cc = c + offs_c[k]
                if 0 <= rr < h and 0 <= cc < w:
                    out[rr, cc] = False
    return out


def walkable_map(belief: np.ndarray, robot_radius_cells: float) -> np.ndarray:
    """Walkable cells of ``belief`` for a disc robot of ``robot_radius_cells`` (see module docstring).

    Args:
        belief: ``uint8 [H, W]`` belief codes (``FREE`` / ``OCCUPIED`` / ``UNKNOWN``).
        robot_radius_cells: robot radius in cells (``robot_radius_m / resolution_m``); 0 = point robot.

    Returns:
        ``bool [H, W]``, True where the robot's centre may be.
    """
    b = check_belief(belief)
    offs_r, offs_c = disc_offsets(float(robot_radius_cells))
    return _walkable_kernel(b, offs_r, offs_c, FREE, OCCUPIED)


def nearest_walkable(
    walkable: np.ndarray, rc: tuple[int, int], max_cells: int = DEFAULT_START_SEARCH_CELLS
) -> tuple[int, int]:
    """``rc`` itself if walkable, else the walkable cell nearest to it (Euclidean, ties by row then col)
    within ``max_cells`` (Chebyshev). Raises :class:`PoseError` when ``rc`` is outside the grid or no
    walkable cell is that close."""
    w = np.asarray(walkable)
    h, wd = w.shape
    try:
        r, c = int(rc[0]), int(rc[1])
    except (TypeError, ValueError, IndexError) as exc:
        raise PoseError(f"start cell must be a (row, col) pair of integers, got {rc!r}") from exc
    if not (0 <= r < h and 0 <= c < wd):
        raise PoseError(f"start cell {(r, c)} is outside the {h}x{wd} grid")
    if w[r, c]:
        return r, c
    r0, r1 = max(0, r - max_cells), min(h, r + max_cells + 1)
    c0, c1 = max(0, c - max_cells), min(wd, c + max_cells + 1)
    rr, cc = np.nonzero(w[r0:r1, c0:c1])
    if rr.size == 0:
        raise PoseError(
            f"start cell {(r, c)} is not walkable and no walkable cell lies within {max_cells} cells "
            "(robot inside an obstacle or in unknown space?)"
        )
    rr = rr + r0
    cc = cc + c0
    d2 = (rr - r) ** 2 + (cc - c) ** 2
    best = np.lexsort((cc, rr, d2))[0]
    return int(rr[best]), int(cc[best])
