"""Exact answers of the walkable map and the modified Dijkstra (Algorithm 1) on small hand-made maps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from frontier4d.errors import ActionError, ConfigError, MapError, PoseError
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.mapping import (
    disc_offsets,
    frontier_flags,
    label_cells,
    modified_dijkstra,
    nearest_walkable,
    walkable_map,
)

S2 = math.sqrt(2.0)


def _grid(rows: list[str]) -> np.ndarray:
    code = {".": FREE, "#": OCCUPIED, "?": UNKNOWN}
    return np.array([[code[ch] for ch in row] for row in rows], dtype=np.uint8)


# Two rooms joined by a one-cell door at (2, 4); unknown space east of the right room.
TWO_ROOMS = _grid(
    [
        "#########",
        "#...#..??",
        "#......??",
        "#...#..??",
        "#########",
    ]
)


def test_corridor_distances_are_exact():
    belief = _grid(["##########", "..........", "##########"])
    res = modified_dijkstra(walkable_map(belief, 0.0), (1, 2))
    np.testing.assert_array_equal(res.dist[1], np.abs(np.arange(10) - 2).astype(float))
    assert np.all(np.isinf(res.dist[[0, 2]]))
    # every corridor cell touches a wall, so all of them are contour cells
    np.testing.assert_array_equal(np.sort(res.contour), np.arange(10, 20))
    assert res.source_rc == (1, 2)
    assert res.parent[1 * 10 + 2] == -1


def test_l_shaped_corridor_uses_diagonals_only_where_allowed():
    belief = _grid(
        [
            "#####",
            "#...#",
            "###.#",
            "###.#",
            "#####",
        ]
    )
    res = modified_dijkstra(walkable_map(belief, 0.0), (1, 1))
    # (1,3)->(2,3) turn: the diagonal (1,2)->(2,3) would cut the corner of (2,2), so it is refused
    assert res.dist[1, 3] == 2.0
    assert res.dist[2, 3] == 3.0
    assert res.dist[3, 3] == 4.0


def test_open_room_distances_are_octile():
    belief = np.full((7, 7), FREE, dtype=np.uint8)
    res = modified_dijkstra(walkable_map(belief, 0.0), (0, 0))
    r, c = np.mgrid[0:7, 0:7]
    octile = np.maximum(r, c) - np.minimum(r, c) + S2 * np.minimum(r, c)
    np.testing.assert_allclose(res.dist, octile, atol=1e-12)


def test_no_path_through_a_one_pixel_diagonal_wall():
    belief = _grid(
        [
            "....#",
            "...#.",
            "..#..",
            ".#...",
            "#....",
        ]
    )
    res = modified_dijkstra(walkable_map(belief, 0.0), (0, 0))
    upper_left = np.array([[r + c < 4 for c in range(5)] for r in range(5)])
    lower_right = np.array([[r + c > 4 for c in range(5)] for r in range(5)])
    assert np.all(np.isfinite(res.dist[upper_left]))
    assert np.all(np.isinf(res.dist[lower_right]))


def test_diagonal_blocked_by_unknown_cells_too():
    # "blocked" = not walkable: unknown cells block a diagonal squeeze just like obstacles
    belief = _grid([".?", "?."])
    res = modified_dijkstra(walkable_map(belief, 0.0), (0, 0))
    assert np.isinf(res.dist[1, 1])


def test_two_rooms_contour_frontier_and_obstacle_sets():
    walk = walkable_map(TWO_ROOMS, 0.0)
    res = modified_dijkstra(walk, (2, 1))
    h, w = TWO_ROOMS.shape
    free_cells = {(r, c) for r in range(h) for c in range(w) if TWO_ROOMS[r, c] == FREE}
    contour = {divmod(int(u), w) for u in res.contour}
    assert contour == free_cells - {(2, 2)}  # (2, 2) is the only free cell with 8 free neighbours
    flags = frontier_flags(TWO_ROOMS, res.contour)
    frontier = {divmod(int(u), w) for u in res.contour[flags]}
    obstacle = {divmod(int(u), w) for u in res.contour[~flags]}
    assert frontier == {(1, 6), (2, 6), (3, 6)}
    assert obstacle == contour - frontier
    # distances through the door; (1, 5) cannot be reached diagonally from the door (corner of (1, 4))
    assert res.dist[2, 4] == 3.0
    assert res.dist[2, 5] == 4.0
    assert res.dist[1, 5] == 5.0
    assert res.dist[1, 6] == pytest.approx(4.0 + S2, abs=1e-12)
    assert res.dist[1, 3] == pytest.approx(1.0 + S2, abs=1e-12)
    # the contour is listed in closing order: non-decreasing distance
    d = res.dist.reshape(-1)[res.contour]
    assert np.all(np.diff(d) >= 0)


def test_path_to_follows_parents_and_matches_distance():
    res = modified_dijkstra(walkable_map(TWO_ROOMS, 0.0), (2, 1))
    path = res.path_to(1, 6)
    assert tuple(path[0]) == (2, 1) and tuple(path[-1]) == (1, 6)
    steps = np.diff(path, axis=0)
    assert np.all(np.abs(steps).max(axis=1) == 1)
    length = sum(S2 if abs(a) + abs(b) == 2 else 1.0 for a, b in steps)
    assert length == pytest.approx(res.dist[1, 6], abs=1e-12)
    with pytest.raises(ActionError):
        res.path_to(0, 0)
    with pytest.raises(ActionError):
        res.path_to(9, 0)


def test_inflation_disc_and_walkable_map():
    r, c = disc_offsets(2.4)
    assert len(r) == 21  # |d|^2 <= 5.76: 1 + 4 + 4 + 4 + 8
    assert disc_offsets(2.4)[0] is r  # cached
    assert len(disc_offsets(0.0)[0]) == 1
    belief = np.full((9, 9), FREE, dtype=np.uint8)
    belief[4, 4] = OCCUPIED
    belief[0, 0] = UNKNOWN
    walk = walkable_map(belief, 1.5)
    expected = np.ones((9, 9), dtype=bool)
    expected[3:6, 3:6] = False  # offsets with dr^2 + dc^2 <= 2.25: the 3x3 block
    expected[0, 0] = False  # unknown is not walkable, but it does not inflate
    np.testing.assert_array_equal(walk, expected)


def test_start_cell_not_walkable_starts_from_nearest_walkable():
    belief = np.full((5, 8), FREE, dtype=np.uint8)
    belief[:, :3] = OCCUPIED
    walk = walkable_map(belief, 0.0)
    assert nearest_walkable(walk, (2, 1)) == (2, 3)
    res = modified_dijkstra(walk, (2, 1))
    assert res.source_rc == (2, 3) and res.requested_rc == (2, 1)
    assert res.dist[2, 3] == 0.0
    with pytest.raises(PoseError, match="no walkable cell"):
        modified_dijkstra(walk, (2, 0), max_start_offset_cells=2)
    with pytest.raises(PoseError, match="outside"):
        modified_dijkstra(walk, (7, 0))


def test_frontier_groups_are_8_connected_components():
    w = 10
    cells = np.array([0 * w + 0, 1 * w + 1, 2 * w + 2, 0 * w + 5, 5 * w + 9, 6 * w + 0])
    labels, n = label_cells(cells, w)
    # (0,0)-(1,1)-(2,2) diagonal chain is one group; (5,9) and (6,0) are not adjacent (row wrap)
    assert n == 4
    assert labels[0] == labels[1] == labels[2]
    assert len({labels[3], labels[4], labels[5], labels[0]}) == 4
    empty_labels, n_empty = label_cells(np.zeros(0, dtype=np.int64), w)
    assert empty_labels.shape == (0,) and n_empty == 0


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(MapError):
        walkable_map(np.zeros((2, 2, 2), dtype=np.uint8), 1.0)
    with pytest.raises(MapError):
        walkable_map(np.full((3, 3), 7, dtype=np.uint8), 1.0)
    with pytest.raises(MapError):
        walkable_map(np.zeros((3, 3), dtype=float), 1.0)
    with pytest.raises(ConfigError):
        walkable_map(np.zeros((3, 3), dtype=np.uint8), -1.0)
    with pytest.raises(MapError):
        modified_dijkstra(np.zeros(5, dtype=bool), (0, 0))
    with pytest.raises(PoseError):
        modified_dijkstra(np.ones((3, 3), dtype=bool), ("a", 0))
