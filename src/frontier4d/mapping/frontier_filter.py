"""Frontiers worth a detour: dropping the slivers real SLAM maps leave along walls and around furniture.

A scan that grazes a ragged wall or a chair leaves one to three unknown cells between free and occupied
ones; each makes a frontier group of a cell or two that a policy drives to, sees nothing behind, and
leaves again, so the decisions of an episode grow with the walls' roughness instead of the building's
area. :func:`frontier_cells_to_drop` removes two kinds of frontier group (``StateConfig`` fields; the
defaults remove nothing, the paper's frontier set):

* **too small**: fewer than ``min_frontier_cells`` cells (explore_lite's ``min_frontier_size``);
* **a sliver by a wall**: at most ``sliver_max_cells`` cells, with a belief-``OCCUPIED`` cell next to one of
  them (8-neighbourhood), and less than ``sliver_min_gain_m2`` of information behind it: the unknown
  cells connected (4-neighbourhood, through unknown cells only) to the group's unknown neighbours within
  ``sliver_gain_radius_m`` of the group's bounding box. A pocket in a wall is a few enclosed unknown
  cells and is dropped; a small frontier that opens onto unknown space (a door seen edge-on, a gap
  between furniture) has a large connected unknown area behind it and stays, however few cells it has.
  The exterior beyond a closed wall is not counted: it is not connected to the group through unknown
  cells.

Dropped cells join the obstacle set (``b = 0``), as blacklisted ones do.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from frontier4d.config import StateConfig
from frontier4d.grid import OCCUPIED, UNKNOWN

_FOUR = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], dtype=bool)


def filter_active(cfg: StateConfig) -> bool:
    """Whether ``cfg`` drops any frontier group at all."""
    return cfg.min_frontier_cells > 1 or cfg.sliver_max_cells > 0


def frontier_cells_to_drop(
    belief: np.ndarray,
    flat_cells: np.ndarray,
    groups: np.ndarray,
    n_groups: int,
    cfg: StateConfig,
    resolution_m: float,
) -> np.ndarray:
    """``bool [F]``: which of the frontier cells ``flat_cells`` (flat indices of ``belief``, in 8-connected
    groups ``groups`` numbered ``0 .. n_groups-1``) belong to a group the module docstring's rules drop."""
    drop = np.zeros(flat_cells.shape[0], dtype=bool)
    if n_groups == 0 or not filter_active(cfg):
        return drop
    sizes = np.bincount(groups, minlength=n_groups)
    drop_group = sizes < cfg.min_frontier_cells
    candidates = np.flatnonzero((sizes <= cfg.sliver_max_cells) & ~drop_group)
    if candidates.size:
        h, w = belief.shape
        rows, cols = np.divmod(flat_cells, w)
        reach = int(math.ceil(cfg.sliver_gain_radius_m / resolution_m))
        min_cells = cfg.sliver_min_gain_m2 / (resolution_m * resolution_m)
        order = np.argsort(groups, kind="stable")
        starts = np.searchsorted(groups[order], np.arange(n_groups + 1))
        for g in candidates:
            idx = order[starts[g] : starts[g + 1]]
            r, c = rows[idx], cols[idx]
            r0, r1 = max(int(r.min()) - reach, 0), min(int(r.max()) + reach + 1, h)
            c0, c1 = max(int(c.min()) - reach, 0), min(int(c.max()) + reach + 1, w)
            win = belief[r0:r1, c0:c1]
            near = np.zeros(win.shape, dtype=bool)
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    rr, cc = r - r0 + dr, c - c0 + dc
                    ok = (rr >= 0) & (rr < win.shape[0]) & (cc >= 0) & (cc < win.shape[1])
                    near[rr[ok], cc[ok]] = True
            if not (near & (win == OCCUPIED)).any():
                continue  # not by a known wall
            lab, _ = ndimage.label(win == UNKNOWN, structure=_FOUR)
            touched = np.unique(lab[near & (lab > 0)])
            gain = int(np.isin(lab, touched).sum()) if touched.size else 0
            if gain < min_cells:
                drop_group[g] = True
    return drop_group[groups]
