"""The ``tour`` baseline: go to the first frontier group of a shortest open tour through the nearest groups.

Nearest-frontier greedy (Yamauchi 1997) never looks past its next goal, so it leaves pockets behind and
comes back for them. Planners such as FUEL (Zhou et al. 2021) and TARE (Cao et al. 2021) instead order
the frontiers by a travelling-salesman tour and follow its first leg. This is that idea on our state:

* The frontier groups of the state (8-connected components of frontier cells) are the tour's stops.
  Groups of fewer than ``min_cells`` cells are dropped while a bigger one exists (the episode stops at
  95% explored, so slivers behind furniture rarely matter; they are still visited when nothing else is
  left).
* The ``k`` stops nearest the robot (geodesic distance) are kept. Each is represented by its
  nearest frontier cell, the cell greedy would drive to.
* Geodesic distances between the stops come from one Dijkstra pass per stop on the walkable map (the
  same C-space graph as the state; a bucket-queue search that keeps only distances), each stopped once
  all stops are final (:func:`~frontier4d.mapping.dial.distances_between`); the distance from the
  robot comes from the state itself.
* The shortest open path robot -> every stop (any end) is solved exactly with Held-Karp dynamic
  programming (``O(2^k k^2)``; ``k = 10`` takes about a millisecond).
* The action is the frontier row of the tour's first stop. With ``discount < 1`` the tour's tail (the
  legs after the first stop, which the frontiers found on the way will change) counts less: stop ``i``
  costs ``d0[i] + discount * tail[i]``, so ``discount = 0`` is greedy over the kept groups.

It reads only the belief map of the bound environment (like the cost method), never the true map.

``dtour`` is the discount-0.5 tour that also skips the groups the fair dead-end rules of
:mod:`frontier4d.planning.deadends` close (belief only: gaps between rays, slivers in corners, closed
unknown pockets).

``ctour`` is ``dtour`` with a memory (``TourConfig.commit_m``): the frontier rows closer than 0.5 m to
the previous decision's goal count 1 m nearer. A decision usually ends before its goal is reached (the
paper's stop rule fires after 1 m^2 of new area), and without the memory the robot then turns to
whichever frontier cell has become nearest: in open space it traces the edge of what it has seen. With
it, it keeps heading where it was going and sweeps in straight lines.

``ptour`` is the same tour with one piece of *privileged* knowledge, for use as a teacher
(:mod:`frontier4d.learning.imitate`) and as a reference, never as a fair baseline: it reads the true map
and drops the frontier groups behind which less than ``hidden_min_cells`` free cells are still unseen
(:func:`group_hidden_areas`: the unknown cells of the true free space, in the connected pieces that touch
the group). Those are the frontiers that only look open: a gap between furniture and a wall, the far side
of a closed room already seen through its door. A real robot learns to guess them from the shape of the
map; the teacher knows them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from scipy import ndimage

from frontier4d.config import check_field_types
from frontier4d.errors import ConfigError
from frontier4d.grid import UNKNOWN
from frontier4d.mapping.dial import distances_between
from frontier4d.planning.deadends import (
    check_rules,
    group_cell_counts,
    group_component_totals,
    rules_active,
)

MAX_STOPS = 14
"""Upper bound on ``TourConfig.k``: Held-Karp needs 2^k * k memory cells."""


@numba.njit(cache=True)
def held_karp_tables(start: np.ndarray, dd: np.ndarray):  # pragma: no cover - numba
    """Held-Karp tables over open paths through stop subsets: ``cost[set, end]`` (the shortest path that
    begins at some stop ``i`` with cost ``start[i]``, covers ``set`` and ends at ``end``) and
    ``first[set, end]``, that path's first stop."""
    k = start.shape[0]
    full = 1 << k
    cost = np.full((full, k), np.inf)
    first = np.full((full, k), -1, dtype=np.int64)
    for i in range(k):
        cost[1 << i, i] = start[i]
        first[1 << i, i] = i
    # the members j of each set (cost[s, j] is inf for every other j) and the stops n outside it, both
    # in increasing order: the updates of the loops over every j and n, in their order, minus no-ops
    bit = np.empty(full, dtype=np.int64)
    for i in range(k):
        bit[1 << i] = i
    for s in range(1, full):
        members = s
        while members:
            low = members & -members
            members ^= low
            j = bit[low]
            c = cost[s, j]
            if c == np.inf:
                continue
            outside = (full - 1) & ~s
            while outside:
                nb = outside & -outside
                outside ^= nb
                n = bit[nb]
                t = s | nb
                nc = c + dd[j, n]
                if nc < cost[t, n]:
                    cost[t, n] = nc
                    first[t, n] = first[s, j]
    return cost, first


@numba.njit(cache=True)
def open_tour_first(d0: np.ndarray, dd: np.ndarray) -> tuple[int, float]:  # pragma: no cover - numba
    """Exact shortest open path from the robot through all ``K`` stops (Held-Karp).

    ``d0[i]`` is the distance robot -> stop i, ``dd[i, j]`` stop i -> stop j. Returns (the first stop of
    an optimal path, its length); ties go to the lower index.
    """
    cost, first = held_karp_tables(d0, dd)
    full = cost.shape[0]
    best = np.inf
    bi = 0
    for j in range(d0.shape[0]):
        if cost[full - 1, j] < best:
            best = cost[full - 1, j]
            bi = first[full - 1, j]
    return bi, best


@numba.njit(cache=True)
def open_tour_costs(d0: np.ndarray, dd: np.ndarray) -> np.ndarray:  # pragma: no cover - numba
    """For every stop ``i``, the length of the shortest open path robot -> ``i`` first -> every other stop.

    ``dd`` must be symmetric: a shortest path that starts at ``i`` and covers a set is the reverse of one
    that ends at ``i``, so one Held-Karp table over paths with a free start (start cost 0) gives all of
    them: ``cost_i = d0[i] + h[all, i]``. Its minimum is :func:`open_tour_first`'s length.
    """
    h, _ = held_karp_tables(np.zeros(d0.shape[0]), dd)
    return d0 + h[h.shape[0] - 1]


@dataclass(frozen=True)
class TourConfig:
    k: int = 10
    """Stops of the tour: the k nearest frontier groups (after the size filter)."""
    min_cells: int = 8
    """Groups with fewer frontier cells are skipped while a bigger group exists."""
    hidden_min_cells: int = 0
    """Privileged (the ``ptour`` teacher; 0 = off): also drop the groups with fewer unseen true free cells
    behind them (:func:`group_hidden_areas`) while a group with as many exists."""
    pocket_min_cells: int = 0
    """Fair dead-end rule (reads only the belief; 0 = off; :mod:`frontier4d.planning.deadends`): also drop
    the groups whose unknown side is a closed pocket of fewer cells while an open group exists."""
    pocket_erode_cells: int = 0
    """Before the pockets are labelled, erode the unknown cells by a disc of this radius (cells), so
    thin unknown strips (gaps between rays, the unseen side of a wall) count as closed."""
    sparse_max_cells: int = 0
    """Fair (0 = off): also drop the groups of fewer cells than this whose surroundings are mostly known
    (``deadends.group_unknown_fractions`` below ``sparse_frac``): a gap between rays, a sliver at a corner."""
    sparse_frac: float = 0.3
    """See ``sparse_max_cells``."""
    sparse_radius_cells: int = 16
    """Half side of the square windows of that rule (16 cells = 1 m at 16 px/m)."""
    discount: float = 1.0
    """Weight of the tour's tail: stop ``i`` costs ``d0[i] + discount * (shortest open path from i
    through the other stops)``. 1 is the shortest tour; 0 is the nearest stop (greedy over the kept
    groups); in between, the far legs of the tour, which new frontiers will change, count less."""
    commit_m: float = 0.0
    """Commitment (0 = off): the frontier rows closer than ``commit_radius_m`` to the previous decision's
    goal cell (``ExploreEnv.last_goal_rc``) count this many metres nearer, both when each group's stop
    row is picked and in the tour's costs. A decision often ends before its goal is reached (the
    paper's stop rule: 1 m^2 of new area); the robot then keeps heading for the spot it was driving to
    instead of turning to a frontier cell that has become a little nearer, so in open space it sweeps in
    straight lines rather than tracing the edge of what it has seen."""
    commit_radius_m: float = 0.5
    """See ``commit_m``."""
    split_m: float = 0.0
    """Split (0 = off; FUEL-style): the frontier groups the filters keep are cut into pieces no longer
    than this many metres along their main axis (:func:`split_group_rows`), and every piece is a stop
    of its own, represented by its row of least :func:`row_costs`. A long frontier (the open edge of a
    room) is then several stops, so the tour plans how to sweep along it, instead of one stop at its
    nearest cell, after which the robot turns to whatever is nearest."""

    def validate(self) -> TourConfig:
        check_field_types(self)
        if not 1 <= self.k <= MAX_STOPS:
            raise ConfigError(f"tour k must be in 1..{MAX_STOPS}, got {self.k}")
        if self.min_cells < 0:
            raise ConfigError(f"tour min_cells must be >= 0, got {self.min_cells}")
        if not 0.0 <= self.discount <= 1.0:
            raise ConfigError(f"tour discount must be in [0, 1], got {self.discount}")
        if not (math.isfinite(self.commit_m) and self.commit_m >= 0.0):
            raise ConfigError(f"tour commit_m must be a finite number >= 0, got {self.commit_m}")
        if not (math.isfinite(self.commit_radius_m) and self.commit_radius_m > 0.0):
            raise ConfigError(f"tour commit_radius_m must be a finite number > 0, got {self.commit_radius_m}")
        if not (math.isfinite(self.split_m) and self.split_m >= 0.0):
            raise ConfigError(f"tour split_m must be a finite number >= 0, got {self.split_m}")
        check_rules(self)
        if self.hidden_min_cells < 0:
            raise ConfigError(f"tour hidden_min_cells must be >= 0, got {self.hidden_min_cells}")
        return self

    @property
    def filters_dead_ends(self) -> bool:
        """True when fair dead-end rules read the belief (``pocket_min_cells`` or ``sparse_max_cells``)."""
        return rules_active(self)

    @property
    def privileged(self) -> bool:
        """True when the stops depend on the true map (``hidden_min_cells > 0``)."""
        return self.hidden_min_cells > 0


def group_hidden_areas(belief: np.ndarray, true_free: np.ndarray, state: Any) -> np.ndarray:
    """Privileged: for every frontier group of ``state``, how many cells of the true free space are still
    unknown in the connected pieces (4-connected) that touch the group (``int64 [n_frontier_groups]``).

    ``belief`` is the belief map the state was built from, ``true_free`` the true free cells (for the
    simulator: ``sim.reachable_free``, the free component the robot is in), both of the state's grid.
    A group facing only unknown wall cells gets 0.
    """
    if int(state.n_frontier_groups) == 0 or len(state.frontier_cells) == 0:
        return np.zeros(int(state.n_frontier_groups), dtype=np.int64)
    labels, n = ndimage.label((belief == UNKNOWN) & true_free)
    return group_component_totals(labels, np.bincount(labels.ravel(), minlength=n + 1), state)


def row_costs(state: Any, config: TourConfig, prev_goal: tuple[int, int] | None = None) -> np.ndarray:
    """``float64 [n_frontier]``: what reaching each frontier row costs the tour, in metres: its path
    distance (the state's ``d``), less ``config.commit_m`` for the rows closer than ``commit_radius_m`` to
    ``prev_goal`` (the previous decision's goal cell; None, or ``commit_m`` 0, leaves ``d`` as is)."""
    nf = int(state.n_frontier)
    cost = state.points[:nf, 3].astype(np.float64)
    if config.commit_m > 0.0 and prev_goal is not None and nf:
        off = (state.cells[:nf] - np.asarray(prev_goal, dtype=np.int64)).astype(np.float64)
        near = np.hypot(off[:, 0], off[:, 1]) * state.resolution_m < config.commit_radius_m
        cost[near] -= config.commit_m
    return cost


def tour_stops(
    state: Any,
    config: TourConfig,
    hidden: np.ndarray | None = None,
    closed: np.ndarray | None = None,
    prev_goal: tuple[int, int] | None = None,
) -> np.ndarray:
    """Frontier rows of the tour's stops (each group's row of least :func:`row_costs`: its nearest row,
    unless ``config.commit_m`` favours a row near ``prev_goal``), cheapest first.

    ``hidden``: :func:`group_hidden_areas` of the state, required when ``config.privileged``.
    ``closed``: ``bool [n_frontier_groups]``, the groups to skip; required when
    ``config.filters_dead_ends`` (then :func:`~frontier4d.planning.deadends.dead_end_groups` of the state)
    and applied whenever given (``ltour`` passes its filter's verdict). Groups below ``min_cells`` are
    dropped; so are closed groups, while an open one exists (the open groups regardless of size when
    every open group is small); then the groups below ``hidden_min_cells``, by the same pattern. When
    nothing is left, every group."""
    return _stops(state, config, row_costs(state, config, prev_goal), hidden, closed)


def _stops(
    state: Any,
    config: TourConfig,
    cost: np.ndarray,
    hidden: np.ndarray | None,
    closed: np.ndarray | None,
    with_units: bool = False,
) -> Any:
    """:func:`tour_stops` from the frontier rows' :func:`row_costs`. With ``with_units``: ``(stops,
    unit of every frontier row, unit count)``, a unit being what one stop stands for: its frontier group,
    or with ``split_m`` its piece (-1 for the rows of groups the filters drop)."""
    groups_of_row = state.frontier_group_of_point[: state.n_frontier]
    # rows are sorted by distance, so with a stable sort by cost the first row of each group is its
    # cheapest one, the nearest among equals
    order = np.argsort(cost, kind="stable")
    groups, first = np.unique(groups_of_row[order], return_index=True)
    first_row = order[first]
    sizes = group_cell_counts(state)[groups]
    keep = sizes >= config.min_cells
    if config.filters_dead_ends and closed is None:
        raise ConfigError("this tour config drops dead ends: pass dead_end_groups(...) as closed")
    if closed is not None:
        keep = _prefer(keep, ~closed[groups])
    if config.privileged:
        if hidden is None:
            raise ConfigError("this tour config is privileged (hidden_min_cells > 0): pass the hidden areas")
        keep = _prefer(keep, hidden[groups] >= config.hidden_min_cells)
    if not keep.any():
        keep[:] = True
    if config.split_m > 0.0:
        reps, unit = _piece_rows(state, cost, groups[keep], config.split_m / state.resolution_m)
        n_units = len(reps)
    else:
        reps, unit, n_units = first_row[keep], groups_of_row, int(state.n_frontier_groups)
    reps = reps[np.argsort(cost[reps], kind="stable")][: config.k]
    return (reps, unit, n_units) if with_units else reps


def split_group_rows(rows: np.ndarray, cells: np.ndarray, max_cells: float) -> list[np.ndarray]:
    """Cut one frontier group into pieces: while a piece spans more than ``max_cells`` along its main
    axis (the first principal direction of its cells), split it at the median along that axis.

    ``rows`` are the group's frontier rows, ``cells`` their ``(row, col)`` cells. Returns the pieces'
    rows, in a fixed order (the axis' sign is made canonical, so the order does not depend on the
    linear-algebra library). The cut puts the cells at or below the median on one side; when that is
    every cell (more than half of them share the highest projection), the cells below the median.
    Every piece but a single cell spans at most ``max_cells`` or cannot be split further (all its
    cells project to one median).

    The pieces depend on the cells (in their order) and ``max_cells`` alone, so the positions they
    give are remembered for the last :data:`PIECE_CACHE_SIZE` groups: most groups come back unchanged
    at the next decision."""
    rows = np.asarray(rows)
    xy = np.asarray(cells, dtype=np.float64)
    key = (xy.shape, xy.tobytes(), float(max_cells))
    positions = _PIECES.get(key)
    if positions is None:
        positions = tuple(_split_positions(xy, float(max_cells)))
        if len(_PIECES) >= PIECE_CACHE_SIZE:
            del _PIECES[next(iter(_PIECES))]  # the oldest entry
        _PIECES[key] = positions
    return [rows[p] for p in positions]


PIECE_CACHE_SIZE = 512
"""How many groups' pieces :func:`split_group_rows` remembers."""

_PIECES: dict[tuple, tuple[np.ndarray, ...]] = {}


def _split_positions(xy: np.ndarray, max_cells: float) -> list[np.ndarray]:
    """:func:`split_group_rows` of the rows ``0 .. len(xy) - 1``: the pieces as positions."""
    out: list[np.ndarray] = []
    todo = [(np.arange(len(xy)), xy)]
    while todo:
        r, c = todo.pop()
        if len(r) < 2:
            out.append(r)
            continue
        # no axis spans more than the bounding box's diagonal: a piece within max_cells of it needs no
        # principal axis to be kept whole (the margin dwarfs the rounding of the projection below)
        span = c.max(axis=0) - c.min(axis=0)
        limit = max_cells - 1e-6
        if limit > 0 and float(span @ span) < limit * limit:
            out.append(r)
            continue
        centred = c - c.mean(axis=0)
        axis = np.linalg.svd(centred, full_matrices=False)[2][0]
        if axis[0] < 0 or (axis[0] == 0 and axis[1] < 0):
            axis = -axis
        proj = centred @ axis
        ranked = np.sort(proj)
        if ranked[-1] - ranked[0] <= max_cells:
            out.append(r)
            continue
        # np.median's value: the middle element, or the mean of the two middle ones
        half = len(r) // 2
        median = ranked[half] if len(r) % 2 else (ranked[half - 1] + ranked[half]) / 2
        low = proj <= median
        if low.all():  # more than half the cells share the highest projection: cut below them
            low = proj < median
            if not low.any():  # every cell projects to the median
                out.append(r)
                continue
        todo.append((r[~low], c[~low]))  # popped second: pieces come out low side first
        todo.append((r[low], c[low]))
    return out


def _piece_rows(
    state: Any, cost: np.ndarray, groups: np.ndarray, max_cells: float
) -> tuple[np.ndarray, np.ndarray]:
    """The stops of ``TourConfig.split_m``: for every piece (:func:`split_group_rows`) of every group in
    ``groups``, its row of least ``cost`` (the first such row); and every frontier row's piece (the
    index of its piece's stop in that list; -1 outside ``groups``)."""
    nf = int(state.n_frontier)
    group_of_row = state.frontier_group_of_point[:nf]
    cells = state.cells[:nf]
    reps = []
    piece_of_row = np.full(nf, -1, dtype=np.int64)
    by_group = np.argsort(group_of_row, kind="stable")  # each group's rows, in row order
    sorted_groups = group_of_row[by_group]
    starts = np.searchsorted(sorted_groups, groups, side="left")
    ends = np.searchsorted(sorted_groups, groups, side="right")
    # a group whose bounding box is shorter than max_cells is one piece (split_group_rows' first test)
    limit = max_cells - 1e-6
    for lo, hi in zip(starts.tolist(), ends.tolist(), strict=True):
        rows = by_group[lo:hi]
        span = cells[rows].max(axis=0) - cells[rows].min(axis=0) if hi > lo else None
        if hi - lo < 2 or (limit > 0 and float(span @ span) < limit * limit):
            pieces = [rows]
        else:
            pieces = split_group_rows(rows, cells[rows], max_cells)
        for piece in pieces:
            piece_of_row[piece] = len(reps)
            reps.append(piece[np.argmin(cost[piece])])
    return np.asarray(reps, dtype=np.int64), piece_of_row


def _prefer(keep: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """``keep & wanted`` if that keeps a group, else ``wanted`` if it does, else ``keep``."""
    return next((m for m in (keep & wanted, wanted) if m.any()), keep)


def _stop_distances(
    state: Any,
    config: TourConfig,
    hidden: np.ndarray | None,
    closed: np.ndarray | None = None,
    prev_goal: tuple[int, int] | None = None,
    with_units: bool = False,
) -> tuple:
    """(the stops' frontier rows, robot -> stop metres ``d0`` (:func:`row_costs`), stop -> stop metres
    ``dd`` (None for a single stop), every frontier row's :func:`row_costs`); with ``with_units``, also
    ``(unit of every row, unit count)`` (:func:`_stops`)."""
    cost = row_costs(state, config, prev_goal)
    reps, unit, n_units = _stops(state, config, cost, hidden, closed, with_units=True)
    d0 = cost[reps]
    extra = ((unit, n_units),) if with_units else ()
    if len(reps) == 1:
        return (reps, d0, None, cost, *extra)
    between = getattr(state, "stop_distances", None)  # a robot-side approximation (FrontierState)
    stops = state.cells[reps] - state.origin
    if between is None:  # the state's move masks, when it keeps them, are the search's graph
        dd = distances_between(state.walkable_window, stops, moves=getattr(state, "moves_window", None))
    else:
        dd = between(stops)
    return (reps, d0, np.minimum(dd, dd.T) * state.resolution_m, cost, *extra)


def _first_costs(d0: np.ndarray, dd: np.ndarray, discount: float) -> np.ndarray:
    """Per stop ``i``: ``d0[i] + discount * (shortest open path from i through the other stops)``."""
    return d0 + discount * (open_tour_costs(d0, dd) - d0)


def choose_tour_row(
    state: Any,
    config: TourConfig,
    hidden: np.ndarray | None = None,
    closed: np.ndarray | None = None,
    prev_goal: tuple[int, int] | None = None,
) -> int:
    """The frontier row the tour policy drives to on a :class:`~frontier4d.mapping.FrontierState`
    (``hidden``, ``closed``, ``prev_goal``: see :func:`tour_stops`)."""
    reps, d0, dd, _ = _stop_distances(state, config, hidden, closed, prev_goal)
    return int(reps[_first_stop(d0, dd, config.discount)])


def _first_stop(
    d0: np.ndarray, dd: np.ndarray | None, discount: float, costs: np.ndarray | None = None
) -> int:
    """Index of the stop the tour visits first: the only one, the first of an exact shortest open tour
    at ``discount`` 1 (:func:`open_tour_first`'s tie-breaking), else the least ``costs``
    (:func:`_first_costs`, computed here when not given)."""
    if dd is None:
        return 0
    if discount == 1.0:
        return int(open_tour_first(d0, dd)[0])
    return int(np.argmin(_first_costs(d0, dd, discount) if costs is None else costs))


def tour_first_costs(
    state: Any,
    config: TourConfig,
    hidden: np.ndarray | None = None,
    closed: np.ndarray | None = None,
    prev_goal: tuple[int, int] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(the stops' frontier rows, for each the length in metres of the shortest open tour that visits it
    first, its tail weighted by ``config.discount``): the tour's view of every candidate it considers,
    for soft imitation labels. Its argmin is :func:`choose_tour_row`'s stop (up to ties)."""
    reps, d0, dd, _ = _stop_distances(state, config, hidden, closed, prev_goal)
    return reps, (d0 if dd is None else _first_costs(d0, dd, config.discount))


def tour_cost_rows(
    state: Any,
    config: TourConfig,
    closed: np.ndarray | None = None,
    prev_goal: tuple[int, int] | None = None,
) -> np.ndarray:
    """``float32 [n_frontier]``: for every frontier row, how many metres longer the tour of ``config``
    (fair: no ``hidden``) is when it visits the row's group first than the best such tour
    (:func:`tour_first_costs`): 0 on the group the tour drives to, ``inf`` on the groups that are not
    among its stops. ``closed`` as in :func:`tour_stops`. The input of ``NetConfig.tour_feature``.

    With ``config.commit_m > 0`` the rows of one group differ: each row also carries how much more
    it costs than its group's stop (:func:`row_costs`, which reads ``prev_goal``), so the value is that
    of the tour which starts at that very row, and 0 marks the tour's own row."""
    if int(state.n_frontier) == 0:
        return np.zeros(0, dtype=np.float32)
    return tour_costs_and_choice(state, config, closed, prev_goal)[0]


def tour_costs_and_choice(
    state: Any,
    config: TourConfig,
    closed: np.ndarray | None = None,
    prev_goal: tuple[int, int] | None = None,
) -> tuple[np.ndarray, int]:
    """(:func:`tour_cost_rows`, :func:`choose_tour_row`) of a fair ``config`` on a state with frontier
    rows, from one pass of the tour (its Dijkstra passes and Held-Karp run once, not twice): what a
    ``dtour`` teacher and the tour channel of its student both read."""
    if config.privileged:
        raise ConfigError("tour_costs_and_choice takes a fair tour config (hidden_min_cells = 0)")
    if int(state.n_frontier) == 0:
        raise ConfigError("the state has no frontier row for the tour to choose")
    reps, d0, dd, cost, (unit, n_units) = _stop_distances(state, config, None, closed, prev_goal, True)
    costs = d0 if dd is None else _first_costs(d0, dd, config.discount)
    rows = _cost_rows(state, reps, costs, cost if config.commit_m > 0.0 else None, unit, n_units)
    return rows, int(reps[_first_stop(d0, dd, config.discount, costs)])


def _cost_rows(
    state: Any,
    reps: np.ndarray,
    costs: np.ndarray,
    row_cost: np.ndarray | None = None,
    unit: np.ndarray | None = None,
    n_units: int | None = None,
) -> np.ndarray:
    """:func:`tour_cost_rows` from the stops' rows and first-visit tour lengths; with ``row_cost``
    (:func:`row_costs`), per row rather than per unit. A unit is what one stop stands for: by default
    the rows' frontier groups; ``unit`` / ``n_units`` give others (the pieces of ``split_m``; -1 = a row
    of no unit, which reads inf)."""
    nf = int(state.n_frontier)
    if unit is None:
        unit, n_units = state.frontier_group_of_point[:nf], int(state.n_frontier_groups)
    per_unit = np.full(int(n_units) + 1, np.inf)  # the last entry: the rows of no unit (-1)
    best = costs.min()
    # no finite tour at all (inf - inf): every stop reads inf
    per_unit[unit[reps]] = costs - best if np.isfinite(best) else np.inf
    out = per_unit[unit]
    if row_cost is not None:
        stop_cost = np.zeros(int(n_units) + 1)
        stop_cost[unit[reps]] = row_cost[reps]
        extra = row_cost - stop_cost[unit]
        out = np.where(np.isfinite(out), out + extra, out)
    return out.astype(np.float32)


def env_hidden_areas(env: Any) -> np.ndarray:
    """Privileged: :func:`group_hidden_areas` of an :class:`~frontier4d.env.ExploreEnv`'s current state,
    from its simulator's belief and true free space."""
    u = env.unwrapped
    return group_hidden_areas(u.sim.belief, u.sim.reachable_free, u.state)
