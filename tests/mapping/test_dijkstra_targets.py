"""The distance-only bucket-queue searches (``distances_between``, ``geodesic_distances``) give exactly
the heap search's distances, also when stopped early."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from frontier4d.errors import PoseError
from frontier4d.mapping.dial import distances_between, geodesic_distances
from frontier4d.mapping.dijkstra import modified_dijkstra


def test_distances_between_equal_full_searches() -> None:
    rng = np.random.default_rng(0)
    walk = rng.random((60, 80)) > 0.25
    free = np.argwhere(walk)
    cells = free[rng.choice(len(free), size=7, replace=False)]
    dd = distances_between(walk, cells)
    for i, (r, c) in enumerate(cells):
        full = modified_dijkstra(walk, (int(r), int(c)), 0).dist
        assert np.array_equal(dd[i], full[cells[:, 0], cells[:, 1]])  # bit for bit, inf included
    assert np.all(np.diag(dd) == 0)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    shape=st.tuples(st.integers(1, 70), st.integers(1, 70)),
    density=st.floats(0.0, 0.6),
)
def test_geodesic_distances_bit_equal_heap(seed: int, shape: tuple[int, int], density: float) -> None:
    # random obstacles plus long straight corridors, where sums of 1 and sqrt(2) of many orders tie
    rng = np.random.default_rng(seed)
    walk = rng.random(shape) >= density
    walk[rng.integers(0, shape[0]), :] = True
    walk[:, rng.integers(0, shape[1])] = True
    start = tuple(int(v) for v in np.argwhere(walk)[rng.integers(0, walk.sum())])
    heap = modified_dijkstra(walk, start, 0).dist
    assert np.array_equal(geodesic_distances(walk, start, 0), heap)


def test_geodesic_distances_long_distances_and_start_rule() -> None:
    # a 600-cell open strip: distances well past the three-bucket ring, diagonal and straight mixed
    walk = np.ones((40, 600), dtype=bool)
    walk[10:30, 100:500:7] = False
    for start in ((0, 0), (20, 300), (39, 599)):
        assert np.array_equal(geodesic_distances(walk, start), modified_dijkstra(walk, start).dist)
    # a start on a blocked cell moves to the same nearest walkable cell as the heap search
    walk[20, 299:302] = False
    assert np.array_equal(geodesic_distances(walk, (20, 300)), modified_dijkstra(walk, (20, 300)).dist)
    with pytest.raises(PoseError):
        geodesic_distances(np.zeros((5, 5), dtype=bool), (2, 2))


def test_distances_between_on_a_small_known_patch_of_a_large_grid() -> None:
    # the searches run on the walkable cells' bounding box; the distances are the full grid's
    rng = np.random.default_rng(3)
    walk = np.zeros((300, 400), dtype=bool)
    walk[120:170, 250:330] = rng.random((50, 80)) > 0.2
    free = np.argwhere(walk)
    cells = free[rng.choice(len(free), size=6, replace=False)]
    cells[0] = free[free[:, 0].argmin()]  # stops on the box's edges
    cells[1] = free[free[:, 1].argmax()]
    dd = distances_between(walk, cells)
    for i, (r, c) in enumerate(cells):
        full = modified_dijkstra(walk, (int(r), int(c)), 0).dist
        assert np.array_equal(dd[i], full[cells[:, 0], cells[:, 1]])
    assert distances_between(walk, cells[:0]).shape == (0, 0)
