"""The compiled dead-end rules and the tours' piece fast path give exactly what the plain code gives: the
pocket bounds are ``group_component_totals`` of the labelled pockets, the sparse rule is the float
filter's verdict (ties included), the pieces are ``split_group_rows`` of every group, and the stop
distances from a state's move masks are those from its walkable map."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.mapping import build_state
from frontier4d.mapping.dial import distances_between
from frontier4d.maps import generate_floorplan
from frontier4d.planning.deadends import (
    DEFAULT_RULES,
    OPEN_POCKET,
    erode_disc,
    group_cell_counts,
    group_component_totals,
    group_pocket_bounds,
    group_unknown_fractions,
    sparse_groups,
)
from frontier4d.planning.tours import _piece_rows, row_costs, split_group_rows, tour_costs_and_choice
from frontier4d.policies.tour import STOUR_CONFIG


def _pocket_reference(belief: np.ndarray, state, erode_cells: int) -> np.ndarray:
    """group_pocket_bounds as it was written first: scipy labels, bincount sizes, numpy totals."""
    unknown = belief == UNKNOWN
    reach = 1
    if erode_cells > 0:
        unknown = erode_disc(unknown, erode_cells)
        reach = erode_cells + 1
    labels, n = ndimage.label(unknown, structure=np.ones((3, 3), dtype=bool))
    sizes = np.bincount(labels.ravel(), minlength=n + 1).astype(np.int64)
    edge = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    sizes[edge[edge > 0]] = OPEN_POCKET
    return np.minimum(group_component_totals(labels, sizes, state, reach), OPEN_POCKET)


def _random_case(seed: int, shape: tuple[int, int], p_unknown: float, n_cells: int):
    """A random belief and a state-like object: random frontier cells in random groups (the rules read
    only the cells, their groups and the group count)."""
    rng = np.random.default_rng(seed)
    belief = np.where(rng.random(shape) < p_unknown, UNKNOWN, FREE).astype(np.uint8)
    belief[rng.random(shape) < 0.1] = OCCUPIED
    n_groups = int(rng.integers(1, 6))
    cells = np.stack([rng.integers(0, shape[0], n_cells), rng.integers(0, shape[1], n_cells)], axis=1)
    groups = rng.integers(0, n_groups, n_cells)
    state = SimpleNamespace(frontier_cells=cells, frontier_groups=groups, n_frontier_groups=n_groups)
    return belief, state


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    shape=st.tuples(st.integers(1, 40), st.integers(1, 40)),
    p_unknown=st.sampled_from([0.2, 0.5, 0.8, 0.95]),
    n_cells=st.integers(1, 60),
    erode=st.sampled_from([0, 1, 2, 3]),
)
def test_pocket_bounds_equal_the_labelled_totals(seed, shape, p_unknown, n_cells, erode) -> None:
    belief, state = _random_case(seed, shape, p_unknown, n_cells)
    got = group_pocket_bounds(belief, state, erode)
    assert got.dtype == np.int64
    assert np.array_equal(got, _pocket_reference(belief, state, erode))


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    shape=st.tuples(st.integers(1, 50), st.integers(1, 50)),
    p_unknown=st.sampled_from([0.1, 0.3, 0.6]),
    n_cells=st.integers(1, 80),
    radius=st.sampled_from([1, 3, 16]),
    frac=st.sampled_from([0.0, 0.1, 0.3, 0.5, 1.0]),
)
def test_sparse_groups_equal_the_float_filter(seed, shape, p_unknown, n_cells, radius, frac) -> None:
    belief, state = _random_case(seed, shape, p_unknown, n_cells)
    cfg = SimpleNamespace(sparse_max_cells=30, sparse_radius_cells=radius, sparse_frac=frac)
    want = (group_cell_counts(state) < 30) & (group_unknown_fractions(belief, state, radius) < frac)
    assert np.array_equal(sparse_groups(belief, state, cfg), want)


def test_sparse_groups_on_an_exact_tie_ask_the_filter() -> None:
    # one group whose exact unknown fraction is the threshold itself: the float filter decides
    belief = np.full((9, 9), FREE, dtype=np.uint8)
    belief[:3, :] = UNKNOWN  # every 9 x 9 window around the centre cell: 27 of 81 unknown
    state = SimpleNamespace(
        frontier_cells=np.array([[4, 4]]), frontier_groups=np.array([0]), n_frontier_groups=1
    )
    filt = group_unknown_fractions(belief, state, 4)
    for frac in (1 / 3, float(filt[0]), np.nextafter(filt[0], 1.0), np.nextafter(filt[0], 0.0)):
        cfg = SimpleNamespace(sparse_max_cells=2, sparse_radius_cells=4, sparse_frac=frac)
        assert sparse_groups(belief, state, cfg).tolist() == [bool(filt[0] < frac)]


def _half_known_state(seed: int):
    """A generated plan with the free cells near the centre known (bench/net.py's kind of state)."""
    occ = generate_floorplan(seed, size=(128, 128))
    free = occ.grid == 0
    rr, cc = np.nonzero(free)
    i = int(np.argmin((rr - 64) ** 2 + (cc - 64) ** 2))
    start = (int(rr[i]), int(cc[i]))
    near = np.hypot(*(np.indices(free.shape) - np.array(start)[:, None, None])) < 30 + 5 * seed
    belief = np.full(free.shape, UNKNOWN, dtype=np.uint8)
    belief[near & free] = FREE
    belief[ndimage.binary_dilation(near & free) & ~free] = OCCUPIED
    return belief, build_state(belief, start, None, occ.resolution_m)


@pytest.mark.parametrize("seed", range(4))
def test_pieces_and_stop_distances_on_generated_states(seed: int) -> None:
    belief, state = _half_known_state(seed)
    assert state.n_frontier > 0 and state.moves_window is not None
    nf = state.n_frontier
    cost = row_costs(state, STOUR_CONFIG, tuple(int(v) for v in state.cells[0]))
    groups = np.unique(state.frontier_group_of_point[:nf])
    reps, piece_of_row = _piece_rows(state, cost, groups, STOUR_CONFIG.split_m / state.resolution_m)
    # the reference: split_group_rows on every group, in group order
    want_reps, want_piece = [], np.full(nf, -1)
    for g in groups:
        rows = np.flatnonzero(state.frontier_group_of_point[:nf] == g)
        for piece in split_group_rows(rows, state.cells[rows], STOUR_CONFIG.split_m / state.resolution_m):
            want_piece[piece] = len(want_reps)
            want_reps.append(piece[np.argmin(cost[piece])])
    assert np.array_equal(reps, want_reps) and np.array_equal(piece_of_row, want_piece)
    # the stop distances from the state's move masks are those of the walkable map
    stops = state.cells[reps[:10]] - state.origin
    w = state.walkable_window
    assert np.array_equal(distances_between(w, stops, moves=state.moves_window), distances_between(w, stops))
    rows, choice = tour_costs_and_choice(state, STOUR_CONFIG, np.zeros(state.n_frontier_groups, bool))
    assert rows.shape == (nf,) and 0 <= choice < nf and rows[choice] == 0.0
    # the rules on a real state: the compiled pocket totals against the plain ones
    got = group_pocket_bounds(belief, state, DEFAULT_RULES.pocket_erode_cells)
    assert np.array_equal(got, _pocket_reference(belief, state, DEFAULT_RULES.pocket_erode_cells))
