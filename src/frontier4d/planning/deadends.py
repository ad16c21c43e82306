"""Fair dead-end rules: which frontier groups can be skipped, read off the belief map alone.

A frontier group is worth a trip only if unseen free space lies behind it. The privileged ``ptour``
teacher (:mod:`frontier4d.planning.tours`) reads that off the true map and skips the groups hiding less
than 1 m^2; on the validation houses that takes the tour from 0.951x to 0.879x greedy's path, and almost
all of the gain (0.885x) comes from groups of fewer than 40 cells. Two belief-only rules tell most of
those apart (measured on the tour's own states, ``docs/results.md``):

* **Closed pocket** (``pocket_min_cells``): the unknown cells are split into 8-connected pockets; a
  pocket that does not reach the grid's border, with fewer cells than the threshold, bounds what every
  group touching it can still reveal (:func:`group_pocket_bounds`). With ``pocket_erode_cells`` the
  unknown cells are first eroded, so a thin strip that opens onto the unknown space only through a
  wall's unseen cells counts as closed too.
* **Sparse surroundings** (``sparse_max_cells``): a small group whose neighbourhood is mostly known (the
  mean unknown fraction of the 1 m windows around its cells is below ``sparse_frac``,
  :func:`group_unknown_fractions`) is a gap between two laser rays or a sliver in a corner; a small
  group that opens onto a room sees mostly unknown cells around it.

The rules never remove every frontier: :func:`allowed_frontier_rows` falls back to the closed groups
when nothing else is left (the episode still has to reach 95%).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numba
import numpy as np
from scipy import ndimage

from frontier4d.errors import ConfigError
from frontier4d.grid import UNKNOWN, mask_bbox


@dataclass(frozen=True)
class DeadEndRules:
    pocket_min_cells: int = 256
    """Close the groups whose unknown side is a closed pocket of fewer cells (0 = off; 256 cells = 1 m^2
    at 16 px/m, the ``ptour`` threshold)."""
    pocket_erode_cells: int = 2
    """Erode the unknown cells by a disc of this radius (cells) before the pockets are labelled."""
    sparse_max_cells: int = 40
    """Close the groups of fewer cells than this in mostly known surroundings (0 = off)."""
    sparse_frac: float = 0.3
    """"Mostly known": the mean unknown fraction of the windows around the group's cells is below this."""
    sparse_radius_cells: int = 16
    """Half side of those square windows (16 cells = 1 m at 16 px/m)."""

    def validate(self) -> DeadEndRules:
        check_rules(self)
        return self


def check_rules(c: Any) -> None:
    """Raise :class:`ConfigError` unless ``c`` (a :class:`DeadEndRules` or an object with its fields)
    holds valid values."""
    if c.pocket_min_cells < 0 or c.pocket_erode_cells < 0:
        raise ConfigError("dead-end rules: pocket_min_cells and pocket_erode_cells must be >= 0")
    if c.sparse_max_cells < 0 or c.sparse_radius_cells < 1 or not 0.0 <= c.sparse_frac <= 1.0:
        raise ConfigError(
            "dead-end rules: sparse_max_cells must be >= 0, sparse_radius_cells >= 1 "
            "and sparse_frac in [0, 1]"
        )


def rules_active(c: Any) -> bool:
    """True when ``c`` closes anything (``pocket_min_cells`` or ``sparse_max_cells`` above 0)."""
    return c.pocket_min_cells > 0 or c.sparse_max_cells > 0


def group_cell_counts(state: Any) -> np.ndarray:
    """Cells of each frontier group of ``state`` (``int64``, indexed by group)."""
    return np.bincount(state.frontier_groups, minlength=int(state.n_frontier_groups))


def group_component_totals(labels: np.ndarray, sizes: np.ndarray, state: Any, reach: int = 1) -> np.ndarray:
    """For every frontier group of ``state``, the total of ``sizes[label]`` over the distinct labelled
    components (``labels > 0``, e.g. from ``ndimage.label``; ``sizes`` has one entry per label, 0 included)
    within ``reach`` cells (Chebyshev) of any of
    its cells (``int64 [n_frontier_groups]``)."""
    total = np.zeros(int(state.n_frontier_groups), dtype=np.int64)
    n = len(sizes) - 1  # sizes is indexed by label, 0 = unlabelled
    if n == 0 or len(state.frontier_cells) == 0:
        return total
    h, w = labels.shape
    fc, fg = state.frontier_cells, state.frontier_groups
    # every cell of the (2 reach + 1)^2 square around every frontier cell at once, clipped to the grid
    off = np.arange(-reach, reach + 1)
    rows = np.clip(fc[:, 0, None] + off, 0, h - 1)[:, :, None]
    cols = np.clip(fc[:, 1, None] + off, 0, w - 1)[:, None, :]
    lab = labels[rows, cols].reshape(len(fc), -1)
    hit = lab > 0
    uniq = np.unique((fg[:, None] * (n + 1) + lab)[hit])
    np.add.at(total, uniq // (n + 1), sizes[uniq % (n + 1)])
    return total


OPEN_POCKET = np.iinfo(np.int64).max // 4
"""The bound :func:`group_pocket_bounds` gives a group whose unknown side reaches the map's border."""


def erode_disc(mask: np.ndarray, radius_cells: int) -> np.ndarray:
    """``bool [H, W]``: ``mask`` eroded by the disc of cells ``dy^2 + dx^2 <= r^2``, cells beyond the grid
    counting as set: ``scipy.ndimage.binary_erosion(mask, disc, border_value=1)``, exactly, in a few
    whole-array passes (the disc as one horizontal run per row offset, each run an erosion along the
    rows) instead of scipy's generic structuring element (about 5x faster on a 1000 x 1000 grid)."""
    m = np.asarray(mask, dtype=bool)
    r = int(radius_cells)
    if r <= 0 or m.size == 0:
        return m.copy()
    h, w = m.shape
    half = [int(np.floor(np.sqrt(r * r - dy * dy) + 1e-9)) for dy in range(r + 1)]
    pad = np.ones((h + 2 * r, w + 2 * r), dtype=bool)  # the border counts as set
    pad[r : r + h, r : r + w] = m
    runs = {0: pad}  # runs[k]: erosion along the rows by the run of half-width k
    for k in range(1, max(half) + 1):
        prev = runs[k - 1]
        cur = prev.copy()
        cur[:, k:] &= pad[:, : w + 2 * r - k]
        cur[:, : w + 2 * r - k] &= pad[:, k:]
        runs[k] = cur
    out = np.ones((h, w), dtype=bool)
    for dy in range(-r, r + 1):
        out &= runs[half[abs(dy)]][r + dy : r + dy + h, r : r + w]
    return out


@numba.njit(cache=True)
def _pocket_totals(labels, n, cells, groups, n_groups, reach, open_size):  # pragma: no cover - numba
    # group_component_totals of the pockets ``labels`` (1..n) with the pockets touching the grid's border
    # counted as ``open_size``: ``cells`` / ``groups`` are the frontier cells and their groups, sorted by
    # group, so a pocket seen again by the same group is recognised by its stamp; int64 sums wrap
    # alike in any order, as numpy's do
    h, w = labels.shape
    size = np.zeros(n + 1, dtype=np.int64)
    for r in range(h):
        for c in range(w):
            size[labels[r, c]] += 1
    for c in range(w):
        size[labels[0, c]] = -1
        size[labels[h - 1, c]] = -1
    for r in range(h):
        size[labels[r, 0]] = -1
        size[labels[r, w - 1]] = -1
    for lab in range(1, n + 1):
        if size[lab] == -1:
            size[lab] = open_size
    total = np.zeros(n_groups, dtype=np.int64)
    stamp = np.full(n + 1, -1, dtype=np.int64)
    for i in range(cells.shape[0]):
        g = groups[i]
        for dr in range(-reach, reach + 1):
            rr = min(max(cells[i, 0] + dr, 0), h - 1)
            for dc in range(-reach, reach + 1):
                cc = min(max(cells[i, 1] + dc, 0), w - 1)
                lab = labels[rr, cc]
                if lab > 0 and stamp[lab] != g:
                    stamp[lab] = g
                    total[g] += size[lab]
    return total


def group_pocket_bounds(belief: np.ndarray, state: Any, erode_cells: int = 0) -> np.ndarray:
    """Fair: for every frontier group of ``state``, an upper bound on the unknown cells it can still
    reveal, read off the belief alone (``int64 [n_frontier_groups]``).

    The unknown cells are split into 8-connected pockets; a pocket that touches the border of the grid
    is open (:data:`OPEN_POCKET`). A group's bound is the total size of the pockets its cells touch
    (8-neighbourhood). A gap between two laser rays, or the unseen corner of a room whose walls are all
    seen, is a small closed pocket. With ``erode_cells > 0`` the unknown cells are first eroded by a disc
    of that radius and a group touches the eroded pockets within ``erode_cells + 1`` cells, so a thin
    strip of unknown cells that opens onto the rest of the unknown space only through a wall's unseen
    cells no longer counts.

    The totals come from one compiled pass (:func:`_pocket_totals`): the same integers as
    :func:`group_component_totals` of the labelled pockets (tested).
    """
    bound = np.zeros(int(state.n_frontier_groups), dtype=np.int64)
    if len(bound) == 0 or len(state.frontier_cells) == 0:
        return bound
    unknown = belief == UNKNOWN
    reach = 1
    if erode_cells > 0:
        unknown = erode_disc(unknown, int(erode_cells))
        reach = int(erode_cells) + 1
    labels, n = ndimage.label(unknown, structure=np.ones((3, 3), dtype=bool))
    by_group = np.argsort(state.frontier_groups, kind="stable")
    cells = np.ascontiguousarray(state.frontier_cells[by_group], dtype=np.int64)
    groups = np.ascontiguousarray(state.frontier_groups[by_group], dtype=np.int64)
    total = _pocket_totals(labels, int(n), cells, groups, len(bound), reach, OPEN_POCKET)
    return np.minimum(total, OPEN_POCKET)


def group_unknown_fractions(belief: np.ndarray, state: Any, radius_cells: int = 16) -> np.ndarray:
    """Fair: for every frontier group, the mean over its cells of the unknown fraction of the
    ``(2 r + 1)``-cell square window around the cell (``float64 [n_frontier_groups]``; cells beyond the
    grid count as known). A frontier that opens onto a room sees mostly unknown cells around it; a gap
    between two laser rays or a sliver in a corner sees mostly known ones."""
    n_groups = int(state.n_frontier_groups)
    if n_groups == 0 or len(state.frontier_cells) == 0:
        return np.zeros(n_groups)
    unknown = (belief == UNKNOWN).astype(np.float64)
    frac = ndimage.uniform_filter(unknown, size=2 * int(radius_cells) + 1, mode="constant")
    fc, fg = state.frontier_cells, state.frontier_groups
    sums = np.bincount(fg, weights=frac[fc[:, 0], fc[:, 1]], minlength=n_groups)
    return sums / np.maximum(group_cell_counts(state), 1)


@numba.njit(cache=True)
def _window_counts(unknown, cells, r):  # pragma: no cover - numba
    # for every cell, the number of unknown cells in the (2 r + 1)-cell square around it, clipped to
    # the grid (a summed-area table: exact integers)
    h, w = unknown.shape
    table = np.zeros((h + 1, w + 1), dtype=np.int64)
    for i in range(h):
        run = 0
        for j in range(w):
            run += unknown[i, j]
            table[i + 1, j + 1] = table[i, j + 1] + run
    out = np.empty(cells.shape[0], dtype=np.int64)
    for k in range(cells.shape[0]):
        r0 = max(cells[k, 0] - r, 0)
        r1 = min(cells[k, 0] + r + 1, h)
        c0 = max(cells[k, 1] - r, 0)
        c1 = min(cells[k, 1] + r + 1, w)
        out[k] = table[r1, c1] - table[r0, c1] - table[r1, c0] + table[r0, c0]
    return out


SPARSE_TIE = 1e-9
"""How close to ``sparse_frac`` a group's exact unknown fraction must come for :func:`sparse_groups` to
decide it with :func:`group_unknown_fractions` itself (its rounding is below 1e-12)."""


def sparse_groups(belief: np.ndarray, state: Any, config: Any) -> np.ndarray:
    """``bool [n_frontier_groups]``: the groups the sparse-surroundings rule of ``config`` closes: fewer
    cells than ``sparse_max_cells`` and :func:`group_unknown_fractions` below ``sparse_frac``.

    Only the small groups' windows are counted, as exact integers (a summed-area table): the fraction of
    a group is then a ratio of integers, and its comparison with ``sparse_frac`` that of the float
    filter unless the two lie within :data:`SPARSE_TIE` (the filter's sums round below 1e-12); then
    the filter itself decides, so the groups are always those of the filter."""
    n_groups = int(state.n_frontier_groups)
    counts = group_cell_counts(state)
    small = counts < config.sparse_max_cells
    if not small.any() or len(state.frontier_cells) == 0:
        return np.zeros(n_groups, dtype=bool)
    r = int(config.sparse_radius_cells)
    fc, fg = state.frontier_cells, state.frontier_groups
    pick = small[fg]
    cells = np.ascontiguousarray(fc[pick], dtype=np.int64)
    unknown = (belief == UNKNOWN).view(np.uint8)
    seen = _window_counts(unknown, cells, r)
    sums = np.bincount(fg[pick], weights=seen, minlength=n_groups)  # integers, exact in float64
    frac = sums[small] / (float((2 * r + 1) ** 2) * np.maximum(counts[small], 1))
    if np.any(np.abs(frac - config.sparse_frac) <= SPARSE_TIE):
        return small & (group_unknown_fractions(belief, state, r) < config.sparse_frac)
    out = np.zeros(n_groups, dtype=bool)
    out[small] = frac < config.sparse_frac
    return out


def dead_end_groups(belief: np.ndarray, state: Any, config: DeadEndRules) -> np.ndarray:
    """``bool [n_frontier_groups]``: the groups ``config``'s rules close (see the module docstring).

    ``config`` is a :class:`DeadEndRules` or anything with its fields (a
    :class:`~frontier4d.planning.tours.TourConfig`)."""
    closed = np.zeros(int(state.n_frontier_groups), dtype=bool)
    if not rules_active(config) or len(state.frontier_cells) == 0:
        return closed
    belief, state = _known_window(belief, state, config)
    if config.pocket_min_cells > 0:
        closed |= group_pocket_bounds(belief, state, config.pocket_erode_cells) < config.pocket_min_cells
    if config.sparse_max_cells > 0:
        closed |= sparse_groups(belief, state, config)
    return closed


def _known_window(belief: np.ndarray, state: Any, config: Any) -> tuple[np.ndarray, Any]:
    """The part of ``belief`` the rules can tell from the whole grid: the box of its known cells grown
    by a margin wider than every window and erosion of ``config``, and the state's frontier cells in
    that box's coordinates. Beyond the box every cell is unknown, so a pocket reaching the box's edge
    reaches the grid's border, each window of a frontier cell lies inside the box (or is cut by the
    grid's own border, as before) and each erosion inside the box sees what it saw before: the rules
    give the same groups on the box, at a fraction of the cost early in an episode on a large grid.

    A :class:`~frontier4d.mapping.FrontierState` built from ``belief`` already holds a box around every
    known cell (its search ``window``); any such box gives the same groups, so it is used instead of
    scanning the grid again. Other states get the box of the known cells."""
    box = getattr(state, "window", None)
    if box is None:
        box = mask_bbox(belief != UNKNOWN)
    if box is None:
        return belief, state
    m = max(int(config.sparse_radius_cells), int(config.pocket_erode_cells) + 1) + 2
    h, w = belief.shape
    r0, r1 = max(0, box[0] - m), min(h, box[1] + m)
    c0, c1 = max(0, box[2] - m), min(w, box[3] + m)
    if (r0, r1, c0, c1) == (0, h, 0, w):
        return belief, state
    window = SimpleNamespace(
        frontier_cells=state.frontier_cells - np.array([r0, c0]),
        frontier_groups=state.frontier_groups,
        n_frontier_groups=state.n_frontier_groups,
    )
    return belief[r0:r1, c0:c1], window


def allowed_frontier_rows(closed: np.ndarray, state: Any, min_cells: int = 0) -> np.ndarray:
    """``bool [n_frontier]``: the frontier rows of ``state`` a policy may choose. Rows of closed groups
    (``closed``, per group) and of groups below ``min_cells`` are dropped; when that leaves none, the
    closed rule alone, and when that leaves none too, every row."""
    nf = int(state.n_frontier)
    group = state.frontier_group_of_point[:nf]
    open_rows = ~np.asarray(closed, dtype=bool)[group]
    big = group_cell_counts(state)[group] >= min_cells
    return next((m for m in (open_rows & big, open_rows) if m.any()), np.ones(nf, dtype=bool))


DEFAULT_RULES = DeadEndRules()
"""The rules of the ``dtour`` policy and of a ``dgcnn`` net with ``NetConfig.action_mask="dead_ends"``."""

MASK_MIN_CELLS = 8
"""Frontier groups below this size are masked too (the tour's ``min_cells``), while a bigger one exists."""


def frontier_mask(belief: np.ndarray, state: Any, rules: DeadEndRules = DEFAULT_RULES) -> np.ndarray:
    """``bool [n_frontier]``: :func:`allowed_frontier_rows` of ``state`` (built from ``belief``) under
    ``rules``, with groups below :data:`MASK_MIN_CELLS` cells masked too."""
    return allowed_frontier_rows(dead_end_groups(belief, state, rules), state, MASK_MIN_CELLS)


def env_allowed_rows(env: Any, rules: DeadEndRules = DEFAULT_RULES) -> np.ndarray:
    """:func:`frontier_mask` of an :class:`~frontier4d.env.ExploreEnv`'s current state."""
    u = env.unwrapped
    return frontier_mask(u.sim.belief, u.state, rules)
