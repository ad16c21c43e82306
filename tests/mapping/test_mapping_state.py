"""The 4D point cloud: ordering, frames, voxel down-sampling, frontier groups, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from frontier4d.config import StateConfig
from frontier4d.errors import ActionError, ConfigError, PoseError
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.mapping import build_state

RES = 1.0 / 16.0


def _two_rooms() -> np.ndarray:
    """Two 12x12 rooms joined by a 6-cell door, the right room's east half unknown."""
    b = np.full((14, 30), FREE, dtype=np.uint8)
    b[0, :] = b[-1, :] = OCCUPIED
    b[:, 0] = b[:, -1] = OCCUPIED
    b[:, 14] = OCCUPIED
    b[4:10, 14] = FREE
    b[1:-1, 22:29] = UNKNOWN
    return b


def test_two_rooms_state_is_frontier_first_and_exact():
    belief = _two_rooms()
    state = build_state(belief, (7, 5), None, RES, StateConfig(inflate_obstacles=False), 0.15)
    nf = state.n_frontier
    # frontier = the free column next to the unknown block (col 21, rows 1..12)
    assert {tuple(x) for x in state.cells[:nf]} == {(r, 21) for r in range(1, 13)}
    assert state.n_frontier_groups == 1
    assert np.all(state.points[:nf, 2] == 1) and np.all(state.points[nf:, 2] == 0)
    # sorted by distance inside each set
    assert np.all(np.diff(state.points[:nf, 3]) >= 0)
    assert np.all(np.diff(state.points[nf:, 3]) >= 0)
    # x, y are cell centres (identity frame), d is geodesic metres
    r, c = state.cells[0]
    assert state.points[0, 0] == pytest.approx((c + 0.5) * RES)
    assert state.points[0, 1] == pytest.approx((r + 0.5) * RES)
    assert state.points[0, 3] == pytest.approx(state.dist_cells[r, c] * RES)
    assert state.dist[r, c] == pytest.approx(state.points[0, 3])
    # the nearest frontier cell from (7, 5) is straight east: (7, 21), 16 cells
    assert tuple(state.cells[0]) == (7, 21)
    assert state.points[0, 3] == pytest.approx(16 * RES)
    assert np.all(state.frontier_group_of_point[:nf] == 0)
    assert np.all(state.frontier_group_of_point[nf:] == -1)
    path = state.path_to(7, 21)
    assert tuple(path[0]) == (7, 5) and len(path) == 17
    assert np.array_equal(state.point_path(0), path)


def test_inflation_shrinks_the_walkable_space():
    belief = _two_rooms()
    state = build_state(belief, (7, 5), None, RES, StateConfig(), 0.15)  # 2.4 cells
    assert not state.walkable[1, 5] and not state.walkable[2, 5] and state.walkable[3, 5]
    # the door (rows 4..9) inflated by 2.4 cells leaves rows 6..7 walkable in column 14
    assert list(np.flatnonzero(state.walkable[:, 14])) == [6, 7]


def test_frames_matrix_callable_and_object_agree():
    belief = _two_rooms()
    theta = 0.7
    t = np.array([0.4, -0.2])
    rot = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    m = np.eye(3)
    m[:2, :2] = rot
    m[:2, 2] = t

    class Frame:
        def world_to_start(self, xy):
            return np.asarray(xy) @ rot.T + t

    cfg = StateConfig(inflate_obstacles=False)
    base = build_state(belief, (7, 5), None, RES, cfg, 0.15)
    for frame in (m, Frame(), lambda xy: np.asarray(xy) @ rot.T + t):
        s = build_state(belief, (7, 5), frame, RES, cfg, 0.15)
        expected = base.points[:, :2].astype(np.float64) @ rot.T + t
        np.testing.assert_allclose(s.points[:, :2], expected, atol=1e-5)
        np.testing.assert_array_equal(s.points[:, 2:], base.points[:, 2:])
    with pytest.raises(ConfigError):
        build_state(belief, (7, 5), np.eye(2), RES, cfg, 0.15)


def test_voxel_downsampling_keeps_order_and_maps_actions_to_cells():
    belief = _two_rooms()
    full = build_state(belief, (7, 5), None, RES, StateConfig(inflate_obstacles=False), 0.15)
    vs = 0.25  # 4x4 cells per voxel
    down = build_state(belief, (7, 5), None, RES, StateConfig(inflate_obstacles=False, voxel_size_m=vs), 0.15)
    nf = down.n_frontier
    assert 0 < nf < full.n_frontier and down.n_points < full.n_points
    assert np.all(down.points[:nf, 2] == 1) and np.all(down.points[nf:, 2] == 0)
    full_f = {tuple(x) for x in full.cells[: full.n_frontier]}
    full_o = {tuple(x) for x in full.cells[full.n_frontier :]}
    voxel = (down.cells + 0.5) * RES // vs
    for i, (r, c) in enumerate(down.cells):
        assert ((r, c) in full_f) == (i < nf)
        assert ((r, c) in full_o) == (i >= nf)
        # the kept point is the nearest cell of its class in its voxel
        same = [
            tuple(x)
            for x in (full.cells[: full.n_frontier] if i < nf else full.cells[full.n_frontier :])
            if tuple((np.asarray(x) + 0.5) * RES // vs) == tuple(voxel[i])
        ]
        assert down.dist_cells[r, c] == min(full.dist_cells[a, b] for a, b in same)
        assert down.points[i, 3] == pytest.approx(full.dist_cells[r, c] * RES)
    # one representative per voxel and class
    for lo, hi in ((0, nf), (nf, down.n_points)):
        keys = {tuple(v) for v in voxel[lo:hi]}
        assert len(keys) == hi - lo
    # frontier col 21, rows 1..12: voxels rows {0,1,2,3} x col 5 -> 4 frontier points
    assert nf == 4
    assert down.n_frontier_groups == full.n_frontier_groups
    # an action (frontier row) maps to a reachable cell with a path
    path = down.point_path(nf - 1)
    assert tuple(path[-1]) == tuple(down.cells[nf - 1])
    # voxel == cell size changes nothing
    cfg_cell = StateConfig(inflate_obstacles=False, voxel_size_m=RES)
    same = build_state(belief, (7, 5), None, RES, cfg_cell, 0.15)
    np.testing.assert_array_equal(same.points, full.points)
    np.testing.assert_array_equal(same.cells, full.cells)


def test_frontier_groups_counted_per_component():
    b = np.full((10, 10), FREE, dtype=np.uint8)
    b[0, :] = b[-1, :] = b[:, 0] = b[:, -1] = OCCUPIED
    b[1:3, 1:3] = UNKNOWN  # top-left pocket
    b[7:9, 7:9] = UNKNOWN  # bottom-right pocket
    s = build_state(b, (5, 5), None, RES, StateConfig(inflate_obstacles=False), 0.15)
    assert s.n_frontier_groups == 2
    g = s.frontier_group_of_point[: s.n_frontier]
    top = s.cells[: s.n_frontier, 0] < 5
    assert len(set(g[top])) == 1 and len(set(g[~top])) == 1 and set(g[top]) != set(g[~top])


def test_no_frontier_when_fully_known():
    b = np.full((8, 8), FREE, dtype=np.uint8)
    b[0, :] = b[-1, :] = b[:, 0] = b[:, -1] = OCCUPIED
    s = build_state(b, (4, 4), None, RES, StateConfig(inflate_obstacles=False), 0.15)
    assert s.n_frontier == 0 and s.n_frontier_groups == 0 and s.n_points == 20
    assert s.points.dtype == np.float32 and s.points.shape == (20, 4)


def test_state_errors():
    b = _two_rooms()
    with pytest.raises(PoseError):
        build_state(b, (0, 0), None, RES, StateConfig(), 0.15, max_start_offset_cells=1)
    with pytest.raises(ConfigError):
        build_state(b, (7, 5), None, 0.0, StateConfig(), 0.15)
    with pytest.raises(ConfigError):
        build_state(b, (7, 5), None, RES, StateConfig(voxel_size_m=-1.0), 0.15)
    s = build_state(b, (7, 5), None, RES, StateConfig(), 0.15)
    with pytest.raises(ActionError):
        s.path_to(0, 0)
    with pytest.raises(ActionError):
        s.point_path(s.n_points)


def test_bench_belief_maps_are_part_known_and_give_both_sets():
    from frontier4d.bench.state import make_belief

    belief, start = make_belief((160, 128), seed=3)
    assert belief.shape == (162, 130)
    assert {FREE, OCCUPIED, UNKNOWN} <= set(np.unique(belief).tolist())
    s = build_state(belief, start, None, RES, StateConfig(), 0.15)
    assert s.n_frontier > 0 and s.n_obstacle > 0 and s.reachable_cells > 100
