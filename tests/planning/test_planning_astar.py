"""A*: exact answers on small maps and equality with the modified Dijkstra distance."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from frontier4d.errors import ActionError, PoseError
from frontier4d.mapping import modified_dijkstra
from frontier4d.planning import astar, path_length_cells


def _walk(rows: list[str]) -> np.ndarray:
    return np.array([[ch == "." for ch in row] for row in rows], dtype=bool)


def test_corridor_path_is_straight():
    walk = _walk(["#########", ".........", "#########"])
    path, length = astar(walk, (1, 0), (1, 8))
    assert length == 8.0
    np.testing.assert_array_equal(path, np.stack([np.ones(9, int), np.arange(9)], axis=1))


def test_open_room_octile_length():
    walk = np.ones((6, 9), dtype=bool)
    path, length = astar(walk, (0, 0), (5, 8))
    assert length == pytest.approx(3 + 5 * math.sqrt(2.0), abs=1e-12)
    assert path_length_cells(path) == pytest.approx(length, abs=1e-12)
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (5, 8)


def test_no_path_through_diagonal_wall_and_around_corner():
    walk = _walk(
        [
            "....#",
            "...#.",
            "..#..",
            ".#...",
            "#....",
        ]
    )
    path, length = astar(walk, (0, 0), (4, 4))
    assert path is None and length == math.inf
    corner = _walk(
        [
            "...",
            ".#.",
            "...",
        ]
    )
    path, length = astar(corner, (0, 1), (1, 2))
    # (0,1) -> (1,2) diagonally would clip the blocked (1,1): go via (0,2)
    assert length == 2.0 and tuple(path[1]) == (0, 2)


def test_goal_and_start_edge_cases():
    walk = _walk(["...", ".#.", "..."])
    assert astar(walk, (0, 0), (1, 1)) == (None, math.inf)
    path, length = astar(walk, (0, 0), (0, 0))
    assert length == 0.0 and path.shape == (1, 2)
    path, length = astar(walk, (1, 1), (2, 2))  # blocked start -> nearest walkable (0, 1)
    assert tuple(path[0]) == (0, 1)
    with pytest.raises(ActionError):
        astar(walk, (0, 0), (3, 0))
    with pytest.raises(PoseError):
        astar(np.zeros((3, 3), dtype=bool), (0, 0), (2, 2))


@st.composite
def walk_start_goal(draw):
    h = draw(st.integers(2, 20))
    w = draw(st.integers(2, 20))
    walk = draw(arrays(np.bool_, (h, w), elements=st.sampled_from([True, True, True, False])))
    cells = np.argwhere(walk)
    if len(cells) == 0:
        walk[0, 0] = True
        cells = np.array([[0, 0]])
    s = tuple(cells[draw(st.integers(0, len(cells) - 1))])
    g = tuple(cells[draw(st.integers(0, len(cells) - 1))])
    return walk, s, g


@settings(max_examples=200, deadline=None)
@given(walk_start_goal())
def test_astar_length_equals_dijkstra_distance(case):
    walk, s, g = case
    d = modified_dijkstra(walk, s).dist[g]
    path, length = astar(walk, s, g)
    if not np.isfinite(d):
        assert path is None and length == math.inf
        return
    assert length == pytest.approx(d, abs=1e-9)
    assert path_length_cells(path) == pytest.approx(d, abs=1e-9)
    assert walk[path[:, 0], path[:, 1]].all()
    steps = np.diff(path, axis=0)
    if len(path) > 1:
        assert np.all(np.abs(steps).max(axis=1) == 1)
    for (r, c), (dr, dc) in zip(path[:-1], steps, strict=True):
        if dr and dc:
            assert walk[r + dr, c] and walk[r, c + dc]
