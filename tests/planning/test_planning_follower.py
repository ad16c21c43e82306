"""execute_decision on the real simulator (laser noise 0) and hand-made maps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from frontier4d.config import NavConfig, SimConfig, StateConfig
from frontier4d.errors import ActionError
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.mapping import build_state
from frontier4d.maps.occupancy import OccupancyMap
from frontier4d.planning import REASONS, execute_decision
from frontier4d.sim.simulator import Simulator

RES = 1.0 / 16.0
NO_STOP = NavConfig(map_change_stop_m2=1e9)


def _two_rooms() -> np.ndarray:
    """40 x 72 cells: two rooms, a 12-cell door in the wall at column 36."""
    g = np.zeros((40, 72), dtype=np.uint8)
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = 1
    g[:, 36] = 1
    g[14:26, 36] = 0
    return g


def _sim(grid: np.ndarray, pose, **cfg) -> Simulator:
    cfg_ = SimConfig(laser_noise_sigma_m=0.0, **cfg)
    sim = Simulator(OccupancyMap(grid, RES), cfg_, np.random.default_rng(0))
    sim.reset(start_pose=pose)
    return sim


def _check_accounting(sim: Simulator, res, steps0: int, path0: float) -> None:
    assert res.reason in REASONS
    assert res.steps == len(res.commands) == sim.steps - steps0
    n_forward = res.commands.count("F")
    assert res.path_length_m == pytest.approx((n_forward - res.collisions) * sim.config.linear_step_m)
    assert sim.path_length_m - path0 == pytest.approx(res.path_length_m)
    assert res.final_rc == sim.robot_cell


def test_frontier_in_the_other_room_is_reached_without_collision():
    # A 0.1 m laser cannot see the goal's unknown neighbours before the robot is within 0.3 m, so the
    # decision must drive all the way (through the door) and end as "reached".
    grid = _two_rooms()
    sim = _sim(grid, (0.5, 0.5, 0.0), laser_range_m=0.1)
    belief = np.where(grid == 1, OCCUPIED, FREE).astype(np.uint8)
    belief = np.pad(belief, 1, constant_values=OCCUPIED)
    belief[25:40, 60:72] = UNKNOWN  # an unexplored corner of the right room (padded coordinates)
    sim.belief[...] = belief
    state = build_state(sim.belief, sim.robot_cell, sim.start_frame, RES, StateConfig(), 0.15)
    assert state.n_frontier > 0
    far = int(np.argmax(state.points[: state.n_frontier, 3]))
    goal = tuple(int(v) for v in state.cells[far])
    assert goal[1] > 37  # in the right room
    result = execute_decision(sim, goal, state.path_to(*goal), NO_STOP, StateConfig(), explored_goal=2.0)
    assert result.reason == "reached"
    assert result.collisions == 0 and sim.collisions == 0
    x, y, _ = sim.pose
    assert math.hypot(x - (goal[1] + 0.5) * RES, y - (goal[0] + 0.5) * RES) <= NO_STOP.goal_tolerance_m
    assert result.path_length_m >= state.points[far, 3] - NO_STOP.goal_tolerance_m - 0.3
    _check_accounting(sim, result, 0, 0.0)
    # every pose along the way was collision-free for the robot's disc
    assert all(sim.is_pose_free(px, py) for px, py, _ in sim.trajectory)


def test_path_none_plans_with_astar_and_same_outcome():
    grid = _two_rooms()
    sim = _sim(grid, (0.5, 0.5, 0.0), laser_range_m=0.1)
    belief = np.pad(np.where(grid == 1, OCCUPIED, FREE).astype(np.uint8), 1, constant_values=OCCUPIED)
    belief[25:40, 60:72] = UNKNOWN
    sim.belief[...] = belief
    state = build_state(sim.belief, sim.robot_cell, sim.start_frame, RES, StateConfig(), 0.15)
    goal = tuple(int(v) for v in state.cells[int(np.argmax(state.points[: state.n_frontier, 3]))])
    result = execute_decision(sim, goal, None, NO_STOP, StateConfig(), explored_goal=2.0)
    assert result.reason == "reached" and result.collisions == 0 and result.replans >= 1


def test_stop_rules_map_change_and_max_steps():
    grid = _two_rooms()
    sim = _sim(grid, (0.5, 0.5, 0.0))
    state = build_state(sim.belief, sim.robot_cell, sim.start_frame, RES, StateConfig(), 0.15)
    assert state.n_frontier > 0
    goal = tuple(int(v) for v in state.cells[int(np.argmax(state.points[: state.n_frontier, 3]))])
    probe = sim.copy()
    capped = execute_decision(
        probe, goal, state.path_to(*goal), NavConfig(max_steps_per_decision=1, map_change_stop_m2=1e9)
    )
    assert capped.steps == 1 and capped.reason in ("max_steps", "not_frontier", "reached")
    result = execute_decision(sim, goal, state.path_to(*goal), NavConfig(map_change_stop_m2=0.5))
    assert result.collisions == 0
    if result.reason == "map_changed":
        assert result.new_known_cells * RES**2 >= 0.5
    else:
        assert result.reason in ("not_frontier", "reached")
    _check_accounting(sim, result, 0, 0.0)


def test_unreachable_goal_and_bad_goal():
    grid = _two_rooms()
    grid[:, 36] = 1  # close the door
    sim = _sim(grid, (0.5, 0.5, 0.0))
    with pytest.raises(ActionError):
        execute_decision(sim, (500, 0), None)
    result = execute_decision(sim, (20, 60), None, NO_STOP)
    assert result.reason == "unreachable" and result.steps == 0


def test_greedy_exploration_of_two_rooms_has_no_collisions():
    grid = _two_rooms()
    sim = _sim(grid, (0.5, 0.5, 0.3))
    for _ in range(60):
        state = build_state(sim.belief, sim.robot_cell, sim.start_frame, RES, StateConfig(), 0.15)
        if state.n_frontier == 0 or sim.explored_ratio() >= 0.95:
            break
        goal = tuple(int(v) for v in state.cells[0])  # nearest frontier
        execute_decision(sim, goal, state.path_to(*goal), NavConfig(), StateConfig())
    assert sim.explored_ratio() >= 0.95
    assert sim.collisions == 0


def test_goal_within_tolerance_only_turns_to_face_it():
    grid = _two_rooms()
    sim = _sim(grid, (0.5, 0.5, 0.0), laser_range_m=0.1, start_rotation_scan=False)
    belief = np.pad(np.where(grid == 1, OCCUPIED, FREE).astype(np.uint8), 1, constant_values=OCCUPIED)
    r, c = sim.robot_cell
    goal = (r + 3, c)  # 3 cells (0.19 m) away, straight "below" the robot (bearing +90 degrees)
    belief[r + 4 : r + 6, c - 1 : c + 2] = UNKNOWN
    sim.belief[...] = belief
    result = execute_decision(sim, goal, None, NO_STOP, StateConfig(), explored_goal=2.0)
    assert result.reason == "reached"
    assert "F" not in result.commands and result.path_length_m == 0.0
    # turned from heading 0 towards +90 degrees in 15-degree steps, within the tolerance
    assert set(result.commands) <= {"+"} and 5 <= len(result.commands) <= 6


def test_swept_path_grid_updated_by_window_equals_the_whole_grid(monkeypatch):
    # the tracker refreshes its obstacle grid only where the scans since the last refresh can have
    # changed the belief; on a noisy episode every refresh must equal ~walkable_map of the whole belief
    from frontier4d.env import ExploreEnv
    from frontier4d.mapping import walkable_map
    from frontier4d.maps import generate_floorplan
    from frontier4d.planning import follower

    refresh = follower._Tracker.refresh_safety
    checked = []

    def checked_refresh(tracker):
        refresh(tracker)
        whole = (~walkable_map(tracker.sim.belief, tracker.radius_cells)).astype(np.uint8)
        checked.append(np.array_equal(whole, tracker.safety_blocked))

    monkeypatch.setattr(follower._Tracker, "refresh_safety", checked_refresh)
    env = ExploreEnv(maps=[generate_floorplan(4, (160, 220))])
    obs, _ = env.reset(seed=2)
    for _ in range(25):
        nearest = int(np.flatnonzero(obs["frontier_mask"])[0])
        obs, _, terminated, truncated, _ = env.step(nearest)
        if terminated or truncated:
            break
    assert len(checked) > 25 and all(checked)
