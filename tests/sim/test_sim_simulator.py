"""Exact answers of the simulator on hand-made maps (noise 0 where the expected value is derived by hand)."""

from __future__ import annotations

import math
import pickle
from dataclasses import replace

import numpy as np
import pytest

from frontier4d.config import SimConfig
from frontier4d.errors import ActionError, ConfigError, MapError, PoseError
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.maps.occupancy import OccupancyMap
from frontier4d.sim import Simulator
from frontier4d.sim.raycast import RAY_CORNER, trace_ray

RES = 1.0 / 16
NOISELESS = SimConfig(laser_noise_sigma_m=0.0)


def _cell_pose(row: float, col: float, theta: float = 0.0) -> tuple[float, float, float]:
    """Unpadded-map pose at continuous cell coordinates (row, col)."""
    return col * RES, row * RES, theta


def _known_cols(sim: Simulator) -> np.ndarray:
    return np.flatnonzero((sim.belief == FREE).any(axis=0))


# ---------------------------------------------------------------- corridor: exact explored ratio
def test_corridor_explored_ratio_after_scripted_moves(corridor_map):
    """Robot centre at map (u, v) = (20.5, 3.5) cells heading +x; range 32 cells, noise 0.

    After the 360-degree start scan every corridor cell whose nearest point is closer than 32 cells is
    known: map cols 1..52 (col 52 starts 31.5 cells ahead; col 53 starts 32.5 ahead) x 5 rows = 260. Each
    forward move adds 4.8 cells: u = 25.3 -> cols up to 57 (57 - 25.3 = 31.7 < 32 < 32.7) and u = 30.1 ->
    cols up to 62 (31.9 < 32 < 32.9). Reachable = 5 x 150 = 750 cells (the corridor behind the thin wall is
    not connected)."""
    sim = Simulator(corridor_map, NOISELESS, np.random.default_rng(0))
    sim.reset(start_pose=_cell_pose(3.5, 20.5, 0.0))
    assert int(sim.reachable_free.sum()) == 750
    pad = sim.pad_cells
    expected = {0: 52, 1: 57, 2: 62}
    for k in range(3):
        if k:
            res = sim.forward()
            assert not res.collided
            assert res.new_free_cells == 25
        last = expected[k]
        assert sim.known_free_cells() == 5 * last
        assert sim.explored_ratio() == pytest.approx(5 * last / 750, abs=0, rel=1e-15)
        cols = _known_cols(sim) - pad
        assert cols.min() == 1 and cols.max() == last
    # the thin lower wall (map row 6) is hit and nothing behind it (rows 7..10) is known
    assert np.all(sim.belief[pad + 7 : pad + 11] == UNKNOWN)
    assert np.any(sim.belief[pad + 6] == OCCUPIED)
    assert sim.path_length_m == pytest.approx(0.6)
    assert sim.steps == 2 and len(sim.trajectory) == 3
    assert sim.start_scan_count == 25


def test_corridor_collisions_counted_and_pose_unchanged(corridor_map):
    """C-space-free map cols are 3..148 (> 2.4 cells from the end walls). From u = 20.5 the 27th forward
    move would reach u = 150.1, so of 32 moves 26 execute (7.8 m) and 6 are refused."""
    sim = Simulator(corridor_map, NOISELESS, np.random.default_rng(0))
    sim.reset(start_pose=_cell_pose(3.5, 20.5, 0.0))
    collided = 0
    for _ in range(32):
        before = sim.pose
        res = sim.forward()
        if res.collided:
            collided += 1
            assert sim.pose == before
        else:
            assert sim.pose[0] == pytest.approx(before[0] + 0.3)
    assert collided == 6 and sim.collisions == 6
    assert sim.path_length_m == pytest.approx(26 * 0.3)
    assert sim.robot_cell == (3 + sim.pad_cells, 145 + sim.pad_cells)
    assert sim.steps == 32 and len(sim.trajectory) == 33
    # turning towards the side wall never collides, and stepping into it (3 cells away) is refused
    sim.rotate(1)
    sim.rotate(1)
    sim.rotate(1)
    sim.rotate(1)
    sim.rotate(1)
    sim.rotate(1)
    assert sim.pose[2] == pytest.approx(math.pi / 2)
    assert sim.forward().collided
    assert sim.collisions == 7


# ---------------------------------------------------------------- two rooms and a door
def test_two_rooms_door_explored_ratio(two_rooms_map):
    """Room A is fully visible from its centre (farthest cell < 18 cells < 32); driving through the door
    and turning a full circle in room B reveals everything: ratio exactly 1."""
    sim = Simulator(two_rooms_map, NOISELESS, np.random.default_rng(0))
    sim.reset(start_pose=_cell_pose(12.5, 11.3, 0.0))
    p = sim.pad_cells
    n_a = n_b = 24 * 25
    n_door = 8
    assert int(sim.reachable_free.sum()) == n_a + n_b + n_door
    room_a = sim.belief[p + 1 : p + 25, p + 1 : p + 26]
    assert np.all(room_a == FREE)
    assert n_a / 1208 < sim.explored_ratio() < 1.0
    for _ in range(6):
        assert not sim.forward().collided
    assert sim.robot_cell == (p + 12, p + 40)
    for _ in range(24):
        sim.rotate(1)
    assert sim.known_free_cells() == n_a + n_b + n_door
    assert sim.explored_ratio() == 1.0
    # the top wall of room A is known as obstacles, and nothing free is ever marked occupied
    assert np.all(sim.belief[p + 0, p + 1 : p + 26] == OCCUPIED)
    assert np.all(sim.belief[sim.gt == 0] != OCCUPIED)


# ---------------------------------------------------------------- thin and diagonal walls
def test_thin_wall_blocks_every_ray():
    """A vertical 1-px wall at col 20 with free space on both sides: scans from many poses on the left
    never make a cell right of the wall known."""
    g = np.zeros((40, 40), dtype=np.uint8)
    g[:, 20] = 1
    sim = Simulator(OccupancyMap(g, RES), SimConfig(laser_noise_sigma_m=0.05), np.random.default_rng(3))
    for row, col in [(5.5, 16.6), (20.0, 17.0), (33.3, 14.1), (10.0, 17.4)]:
        sim.reset(start_pose=_cell_pose(row, col, 0.3))
        for _ in range(10):
            sim.rotate(1)
        p = sim.pad_cells
        assert np.all(sim.belief[p : p + 40, p + 21 : p + 40] == UNKNOWN)
        assert np.any(sim.belief[p : p + 40, p + 20] == OCCUPIED)


def test_diagonal_wall_blocks_rays_including_exact_corners(diagonal_map):
    """The staircase diagonal is opaque: no cell below it becomes known, even for beams through the exact
    corner points between two wall cells (robot at a cell centre, beam at 135 degrees)."""
    cfg = SimConfig(laser_noise_sigma_m=0.0, laser_range_m=3.0)
    sim = Simulator(diagonal_map, cfg, np.random.default_rng(0))
    p = sim.pad_cells
    rows, cols = np.mgrid[0:40, 0:40]
    below = np.zeros(sim.gt.shape, dtype=bool)
    below[p : p + 40, p : p + 40] = cols < rows
    # robot at the centre of map cell (8, 13): the 135-degree beam passes the corners (9, 13), (10, 12),
    # (11, 11) -- the last one between wall cells (10, 10) and (11, 11)
    sim.reset(start_pose=_cell_pose(8.5, 13.5, 3 * math.pi / 4))
    u0, v0 = (13.5 + p), (8.5 + p)
    buf = [np.empty(64, np.int64), np.empty(64, np.int64), np.empty(64, np.float64)]
    n, kind, t_hit, r1, c1, r2, c2 = trace_ray(
        sim.gt, u0, v0, math.cos(3 * math.pi / 4), math.sin(3 * math.pi / 4), 48.0, *buf
    )
    assert kind == RAY_CORNER
    assert {(r1 - p, c1 - p), (r2 - p, c2 - p)} == {(10, 10), (11, 11)}
    assert t_hit == pytest.approx(2.5 * math.sqrt(2))
    assert sim.belief[p + 10, p + 10] == OCCUPIED and sim.belief[p + 11, p + 11] == OCCUPIED
    assert not np.any((sim.belief != UNKNOWN) & below)
    for pose in [(5.5, 30.5, 2.0), (2.2, 25.7, 2.4), (15.0, 33.0, math.pi)]:
        sim.reset(start_pose=_cell_pose(*pose))
        for _ in range(30):
            sim.rotate(-1)
            sim.forward()
        assert not np.any((sim.belief != UNKNOWN) & below)
        assert not np.any(sim.reachable_free & below)


# ---------------------------------------------------------------- start poses and errors
def test_start_pose_errors(corridor_map):
    sim = Simulator(corridor_map, SimConfig(), np.random.default_rng(0))
    with pytest.raises(PoseError, match="reset"):
        sim.forward()
    with pytest.raises(PoseError, match="inside an obstacle"):
        sim.reset(start_pose=_cell_pose(6.5, 50.5))  # the thin wall
    with pytest.raises(PoseError, match="disc"):
        sim.reset(start_pose=_cell_pose(1.5, 50.5))  # free cell next to the wall
    with pytest.raises(PoseError, match="outside the map"):
        sim.reset(start_pose=(-0.1, 0.2, 0.0))
    with pytest.raises(PoseError, match="outside the map"):
        sim.reset(start_pose=(100.0, 0.2, 0.0))
    with pytest.raises(PoseError, match="three numbers"):
        sim.reset(start_pose=(1.0, 0.2))
    with pytest.raises(PoseError, match="finite"):
        sim.reset(start_pose=(float("nan"), 0.2, 0.0))
    sim.reset()
    with pytest.raises(ActionError):
        sim.rotate(2)


def test_bad_construction():
    g = np.zeros((4, 4), dtype=np.uint8)
    with pytest.raises(MapError, match="disc"):
        Simulator(OccupancyMap(g, RES), SimConfig(), np.random.default_rng(0))  # too small for the robot
    g = np.zeros((30, 30), dtype=np.uint8)
    with pytest.raises(ConfigError, match="m/cell"):
        Simulator(OccupancyMap(g, 0.05), SimConfig(), np.random.default_rng(0))
    with pytest.raises(ConfigError, match="Generator"):
        Simulator(OccupancyMap(g, RES), SimConfig(), 0)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="outer_pad_cells"):
        Simulator(OccupancyMap(g, RES), SimConfig(outer_pad_cells=0), np.random.default_rng(0))


def test_random_start_is_collision_free_and_in_largest_component(two_rooms_map):
    g = two_rooms_map.grid.copy()
    g = np.hstack([g, np.zeros((26, 12), np.uint8)])  # a small extra room right of B (x 53..64)
    g[:, 52] = 1
    g[:, -1] = 1
    g[0] = g[-1] = 1
    sim = Simulator(OccupancyMap(g, RES), SimConfig(), np.random.default_rng(5))
    p = sim.pad_cells
    for _ in range(40):
        x, y, th = sim.reset()
        assert sim.is_pose_free(x, y)
        r, c = sim.robot_cell
        assert c - p < 52
        assert -math.pi <= th < math.pi
        assert sim.start_frame is not None and sim.start_pose == sim.pose


def test_map_sim_conversions(corridor_map):
    sim = Simulator(corridor_map, SimConfig(), np.random.default_rng(0))
    sim.reset(start_pose=(1.3, 0.22, 0.5))
    assert sim.sim_to_map_pose(sim.pose) == pytest.approx((1.3, 0.22, 0.5))
    assert sim.map_to_sim(0.0, 0.0) == (RES, RES)
    xs, ys = sim.sim_to_map(np.array([RES, 1.0]), np.array([RES, 2.0]))
    np.testing.assert_allclose(xs, [0.0, 1.0 - RES])
    assert sim.gt.shape == (13, 154) and sim.gt[0].all() and sim.gt[:, -1].all()


# ---------------------------------------------------------------- reproducibility, pickling, copies
def _random_episode(sim: Simulator, seed: int, n: int = 150) -> None:
    acts = np.random.default_rng(seed).choice(3, size=n, p=[0.6, 0.2, 0.2])
    for a in acts:
        if a == 0:
            sim.forward()
        else:
            sim.rotate(1 if a == 1 else -1)


def test_same_seed_same_episode(two_rooms_map):
    runs = []
    for _ in range(2):
        sim = Simulator(two_rooms_map, SimConfig(), np.random.default_rng(42))
        sim.reset()
        _random_episode(sim, 7)
        runs.append(sim)
    a, b = runs
    assert np.array_equal(a.belief, b.belief)
    assert a.trajectory == b.trajectory
    assert (a.collisions, a.steps, a.path_length_m) == (b.collisions, b.steps, b.path_length_m)
    assert np.array_equal(a.last_scan_ranges_m, b.last_scan_ranges_m)
    c = Simulator(two_rooms_map, SimConfig(), np.random.default_rng(43))
    c.reset()
    assert c.start_pose != a.start_pose


def test_numba_and_numpy_backends_give_identical_episodes(two_rooms_map):
    sims = []
    for backend in ("numba", "numpy"):
        sim = Simulator(two_rooms_map, SimConfig(), np.random.default_rng(11), backend=backend)
        sim.reset()
        _random_episode(sim, 3, n=60)
        sims.append(sim)
    a, b = sims
    assert np.array_equal(a.belief, b.belief)
    assert a.trajectory == b.trajectory and a.collisions == b.collisions
    assert a.known_free_cells() == b.known_free_cells() == int((a.belief == FREE).sum())
    assert a.explored_ratio() == b.explored_ratio()


def test_pickle_and_copy_continue_identically(two_rooms_map):
    sim = Simulator(two_rooms_map, SimConfig(), np.random.default_rng(1))
    sim.reset()
    _random_episode(sim, 1, n=20)
    clone = pickle.loads(pickle.dumps(sim))
    cheap = sim.copy()
    assert cheap.gt is sim.gt  # shared, read-only
    assert not sim.gt.flags.writeable and not clone.gt.flags.writeable
    belief_before = sim.belief.copy()
    pose_before = sim.pose
    _random_episode(cheap, 2, n=30)
    assert np.array_equal(sim.belief, belief_before) and sim.pose == pose_before  # copy is independent
    for s in (sim, clone):
        _random_episode(s, 2, n=30)
    for s in (clone, cheap):
        assert np.array_equal(s.belief, sim.belief)
        assert s.trajectory == sim.trajectory
        assert s.explored_ratio() == sim.explored_ratio()


def test_belief_invariants_and_known_count(two_rooms_map):
    sim = Simulator(two_rooms_map, replace(SimConfig(), laser_noise_sigma_m=0.1), np.random.default_rng(2))
    sim.reset()
    _random_episode(sim, 5, n=80)
    assert np.all(sim.gt[sim.belief == FREE] == 0)
    assert np.all(sim.gt[sim.belief == OCCUPIED] == 1)
    assert sim.known_free_cells() == int((sim.belief == FREE).sum())
    assert sim.explored_ratio() == int(((sim.belief == FREE) & sim.reachable_free).sum()) / int(
        sim.reachable_free.sum()
    )


def test_start_rotation_scan_off_and_fov_360(corridor_map):
    sim = Simulator(
        corridor_map, SimConfig(start_rotation_scan=False, laser_noise_sigma_m=0.0), np.random.default_rng(0)
    )
    sim.reset(start_pose=_cell_pose(3.5, 60.5, 0.0))
    assert sim.start_scan_count == 1 and sim.n_beams == 181
    cols = _known_cols(sim) - sim.pad_cells
    assert cols.min() == 60 and cols.max() == 92  # only ahead (and the robot's own column)
    sim360 = Simulator(
        corridor_map,
        SimConfig(laser_fov_deg=360.0, start_rotation_scan=False, laser_noise_sigma_m=0.0),
        np.random.default_rng(0),
    )
    sim360.reset(start_pose=_cell_pose(3.5, 60.5, 0.0))
    assert sim360.n_beams == 360
    cols = _known_cols(sim360) - sim360.pad_cells
    assert cols.min() == 28 and cols.max() == 92
