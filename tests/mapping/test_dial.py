"""The bucket-queue Algorithm 1 (``dial_dijkstra``, ``build_state(exact_parents=False)``) gives the heap
search's distances, contour and state bit for bit, with shortest paths read off the distances; the
coarse stop-to-stop distances never cross a wall of the C-space."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.mapping import build_state, dijkstra, walkable_map
from frontier4d.mapping.dial import coarse_distances_between, dial_dijkstra, distances_between
from frontier4d.mapping.dijkstra import NEIGHBOUR_DC, NEIGHBOUR_DR, modified_dijkstra

SQRT2 = float(np.sqrt(2.0))


def _random_walk(seed: int, shape: tuple[int, int], density: float) -> tuple[np.ndarray, tuple[int, int]]:
    rng = np.random.default_rng(seed)
    walk = rng.random(shape) >= density
    walk[rng.integers(0, shape[0]), :] = True
    walk[:, rng.integers(0, shape[1])] = True
    start = tuple(int(v) for v in np.argwhere(walk)[rng.integers(0, walk.sum())])
    return walk, start


def _check_path(walk: np.ndarray, dist: np.ndarray, path: np.ndarray, target: tuple[int, int]) -> None:
    """A path of graph steps from a distance-0 cell to ``target`` whose length is ``dist[target]``."""
    assert tuple(path[-1]) == target and dist[tuple(path[0])] == 0.0
    length = 0.0
    steps = set(zip(NEIGHBOUR_DR.tolist(), NEIGHBOUR_DC.tolist(), strict=True))
    for (r0, c0), (r1, c1) in zip(path[:-1], path[1:], strict=True):
        dr, dc = int(r1 - r0), int(c1 - c0)
        assert (dr, dc) in steps and walk[r1, c1]
        if dr and dc:
            assert walk[r0 + dr, c0] and walk[r0, c0 + dc]  # the diagonal rule
        length = length + (SQRT2 if dr and dc else 1.0)
    assert length == pytest.approx(dist[target], abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    shape=st.tuples(st.integers(1, 60), st.integers(1, 60)),
    density=st.floats(0.0, 0.6),
)
def test_dial_dijkstra_equals_the_heap_search(seed: int, shape: tuple[int, int], density: float) -> None:
    walk, start = _random_walk(seed, shape, density)
    heap = modified_dijkstra(walk, start, 0)
    dial = dial_dijkstra(walk, start, 0)
    assert np.array_equal(dial.dist, heap.dist)
    assert dial.parent is None and dial.source_rc == heap.source_rc
    assert sorted(dial.contour.tolist()) == sorted(heap.contour.tolist())
    d = dial.dist.reshape(-1)[dial.contour]
    assert np.all(np.diff(d) >= 0)  # sorted by distance, ties by flat index
    ties = np.diff(d) == 0
    assert np.all(np.diff(dial.contour)[ties] > 0)
    rng = np.random.default_rng(seed)
    reach = np.argwhere(np.isfinite(heap.dist))
    for r, c in reach[rng.choice(len(reach), size=min(5, len(reach)), replace=False)]:
        path = dial.path_to(int(r), int(c))
        _check_path(walk, dial.dist, path, (int(r), int(c)))
        assert len(path) == len(heap.path_to(int(r), int(c)))  # as many steps as the heap's path
        assert dial.dist[int(r), int(c)] == heap.dist[int(r), int(c)]


def test_distances_between_from_a_blocked_cell_equals_the_heap() -> None:
    # a search may start on a non-walkable cell (a teammate's or the oracle's start): the heap's steps
    rng = np.random.default_rng(5)
    walk = rng.random((40, 50)) > 0.3
    walk[20, 25] = False
    free = np.argwhere(walk)
    cells = np.vstack([[20, 25], free[rng.choice(len(free), size=4, replace=False)]])
    dd = distances_between(walk, cells)
    s = 20 * 50 + 25  # the heap kernel itself, started on the blocked cell
    moves = dijkstra.move_masks(walk)
    full = dijkstra._dijkstra_kernel(moves, 40, 50, s, np.zeros(0, dtype=np.int64))[0]
    assert np.array_equal(dd[0], full.reshape(walk.shape)[cells[:, 0], cells[:, 1]])
    assert np.isfinite(dd[0, 1:]).any()


def _floor_plan(seed: int) -> np.ndarray:
    """A belief with rooms, walls 1-2 cells thick, doors and unknown patches."""
    rng = np.random.default_rng(seed)
    b = np.full((90, 110), FREE, dtype=np.uint8)
    for _ in range(8):
        if rng.random() < 0.5:
            r = int(rng.integers(5, 85))
            b[r : r + int(rng.integers(1, 3)), :] = OCCUPIED
        else:
            c = int(rng.integers(5, 105))
            b[:, c : c + int(rng.integers(1, 3))] = OCCUPIED
    for _ in range(12):  # doors
        r, c = int(rng.integers(0, 86)), int(rng.integers(0, 106))
        b[r : r + 5, c : c + 5] = FREE
    for _ in range(4):
        r, c = int(rng.integers(0, 80)), int(rng.integers(0, 100))
        b[r : r + int(rng.integers(1, 10)), c : c + int(rng.integers(1, 10))] = UNKNOWN
    return b


@pytest.mark.parametrize("seed", range(6))
def test_build_state_without_parents_is_the_same_state(seed: int) -> None:
    belief = _floor_plan(seed)
    walk = walkable_map(belief, 1.9)
    start = tuple(int(v) for v in np.argwhere(walk)[0])
    a = build_state(belief, start, None, 0.0625, robot_radius_m=0.119)
    b = build_state(belief, start, None, 0.0625, robot_radius_m=0.119, exact_parents=False)
    for name in (
        "points",
        "cells",
        "frontier_group_of_point",
        "frontier_cells",
        "obstacle_cells",
        "frontier_groups",
        "walkable_window",
        "dist_window",
    ):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert (a.n_frontier, a.n_frontier_groups, a.source_rc, a.window) == (
        b.n_frontier,
        b.n_frontier_groups,
        b.source_rc,
        b.window,
    )
    assert b.parent_window is None and np.array_equal(b.parent, a.parent)  # the heap's, on demand
    for r, c in a.cells[:: max(1, a.n_points // 10)]:
        pa, pb = a.path_to(int(r), int(c)), b.path_to(int(r), int(c))
        _check_path(b.walkable, b.dist_cells, pb, (int(r), int(c)))
        assert tuple(pa[0]) == tuple(pb[0]) and tuple(pa[-1]) == tuple(pb[-1])


@pytest.mark.parametrize("seed", range(6))
def test_coarse_distances_never_cross_a_wall(seed: int) -> None:
    # walls one or two cells thick, inflated by the explorer's 1.9 cells: the 2x2 blocks never leak
    # across a wall, never lose a passage, and stay within a few cells of the exact distances
    belief = _floor_plan(seed)
    walk = walkable_map(belief, 1.9)
    free = np.argwhere(walk)
    rng = np.random.default_rng(seed)
    cells = free[rng.choice(len(free), size=min(10, len(free)), replace=False)]
    exact = distances_between(walk, cells)
    approx = coarse_distances_between(walk, cells)
    assert np.array_equal(np.isinf(exact), np.isinf(approx))
    assert np.all(np.diag(approx) == 0)
    fin = np.isfinite(exact)
    assert np.all(np.abs(approx[fin] - exact[fin]) <= 3.0 + 0.1 * exact[fin])
