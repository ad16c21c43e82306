"""The robot-start frame (homogeneous transform) round trips and known values."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from frontier4d.config import SimConfig
from frontier4d.errors import PoseError
from frontier4d.sim import Frame2D, Simulator


def test_known_values():
    f = Frame2D.from_pose((1.0, 2.0, math.pi / 2))  # start heading along world +y
    np.testing.assert_allclose(f.world_to_start((1.0, 3.0)), (1.0, 0.0), atol=1e-12)  # 1 m ahead
    np.testing.assert_allclose(f.world_to_start((0.0, 2.0)), (0.0, 1.0), atol=1e-12)  # +y_start = -x_world
    np.testing.assert_allclose(f.start_to_world((0.0, 0.0)), (1.0, 2.0), atol=1e-12)
    np.testing.assert_allclose(f.matrix @ f.inverse, np.eye(3), atol=1e-12)
    assert f.world_to_start(np.zeros((0, 2))).shape == (0, 2)
    assert f.heading_to_start(math.pi) == pytest.approx(math.pi / 2)


@settings(max_examples=80, deadline=None)
@given(x0=st.floats(-50, 50), y0=st.floats(-50, 50), th=st.floats(-10, 10), seed=st.integers(0, 2**31))
def test_round_trip_and_rigidity(x0, y0, th, seed):
    f = Frame2D(x0, y0, th)
    pts = np.random.default_rng(seed).uniform(-20, 20, (7, 2))
    s = f.world_to_start(pts)
    np.testing.assert_allclose(f.start_to_world(s), pts, atol=1e-9)
    homog = np.c_[s, np.ones(7)] @ f.matrix.T
    np.testing.assert_allclose(homog[:, :2], pts, atol=1e-9)
    d_world = np.linalg.norm(pts[0] - pts[1:], axis=1)
    d_start = np.linalg.norm(s[0] - s[1:], axis=1)
    np.testing.assert_allclose(d_world, d_start, atol=1e-9)
    np.testing.assert_allclose(f.world_to_start(pts[3]), s[3], atol=1e-12)


def test_grid_to_start_and_errors():
    f = Frame2D(0.5, 0.25, 0.0)
    np.testing.assert_allclose(f.grid_to_start([0, 3], [2, 0], 0.25), [[0.125, -0.125], [-0.375, 0.625]])
    with pytest.raises(PoseError):
        f.world_to_start(np.zeros((3, 3)))
    with pytest.raises(PoseError):
        f.grid_to_start([1, 2], [1], 0.1)
    g = pickle.loads(pickle.dumps(f))
    np.testing.assert_array_equal(g.matrix, f.matrix)


def test_sim_start_frame_puts_robot_at_origin_heading_x():
    from frontier4d.maps.occupancy import OccupancyMap

    g = np.zeros((30, 30), np.uint8)
    sim = Simulator(OccupancyMap(g, 1 / 16), SimConfig(), np.random.default_rng(4))
    x, y, th = sim.reset()
    np.testing.assert_allclose(sim.start_frame.world_to_start((x, y)), (0.0, 0.0), atol=1e-12)
    ahead = (x + 0.3 * math.cos(th), y + 0.3 * math.sin(th))
    np.testing.assert_allclose(sim.start_frame.world_to_start(ahead), (0.3, 0.0), atol=1e-12)
    r, c = sim.robot_cell
    np.testing.assert_allclose(
        sim.start_frame.grid_to_start([r], [c], sim.resolution_m), [[0.0, 0.0]], atol=1e-12
    )


def test_mask_bbox_is_the_half_open_box_of_the_true_cells() -> None:
    import numpy as np

    from frontier4d.grid import mask_bbox

    m = np.zeros((7, 9), dtype=bool)
    assert mask_bbox(m) is None
    m[2, 3] = m[5, 1] = True
    r0, r1, c0, c1 = mask_bbox(m)
    assert (r0, r1, c0, c1) == (2, 6, 1, 4)
    assert m[r0:r1, c0:c1].sum() == m.sum()
