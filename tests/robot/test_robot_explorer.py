"""The robot API (frontier4d.robot.Explorer): goals on live maps, frames, state between calls, bad input."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from robot_helpers import check_goal

from frontier4d.errors import ConfigError, MapError, PoseError
from frontier4d.robot import Explorer, ExplorerConfig, grid_from_msg
from frontier4d.robot.grid import resample_belief


def _msg(grid, res, origin):
    x, y, yaw = origin
    q = SimpleNamespace(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    info = SimpleNamespace(
        width=grid.shape[1],
        height=grid.shape[0],
        resolution=res,
        origin=SimpleNamespace(position=SimpleNamespace(x=x, y=y, z=0.0), orientation=q),
    )
    return SimpleNamespace(info=info, data=grid.reshape(-1).tolist())


@pytest.mark.parametrize("policy", ["greedy", "stour", "dgcnn", "cost"])
def test_goal_is_known_free_clear_and_in_the_map_frame(snapshots, policy):
    ex = Explorer(ExplorerConfig(policy=policy))
    for s in snapshots[1:4]:
        r = ex.update(s.grid, s.resolution_m, s.origin, s.pose)
        assert not r.done and r.reason in ("frontier", "committed")
        check_goal(r, s.grid, s.resolution_m, s.origin)
        assert r.n_frontier_cells > 0 and r.explored_area_m2 > 0
        d = r.to_dict()
        assert list(d)[:4] == ["done", "goal", "path", "reason"]
        assert set(d["goal"]) == {"x", "y", "yaw"}


def test_goal_follows_the_map_frame_exactly(snapshots):
    """Shifting the origin (and the pose with it) shifts the goal and path by the same amount; a rotated
    origin rotates them."""
    s = snapshots[2]
    base = Explorer(ExplorerConfig(policy="greedy")).update(s.grid, s.resolution_m, s.origin, s.pose)
    dx, dy = 3.3, -1.7
    shifted = Explorer(ExplorerConfig(policy="greedy")).update(
        s.grid,
        s.resolution_m,
        (s.origin[0] + dx, s.origin[1] + dy, 0.0),
        (s.pose[0] + dx, s.pose[1] + dy, s.pose[2]),
    )
    assert np.allclose(np.array(shifted.goal[:2]) - base.goal[:2], (dx, dy), atol=1e-9)
    assert np.allclose(shifted.path - base.path, (dx, dy), atol=1e-9)
    th = 0.7
    rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    o = np.array(s.origin[:2])
    pose_r = (*(rot @ (np.array(s.pose[:2]) - o) + o), s.pose[2] + th)
    rotated = Explorer(ExplorerConfig(policy="greedy")).update(s.grid, s.resolution_m, (*o, th), pose_r)
    assert np.allclose(rotated.goal[:2], rot @ (np.array(base.goal[:2]) - o) + o, atol=1e-9)
    assert math.isclose(
        (rotated.goal[2] - base.goal[2] - th + math.pi) % (2 * math.pi) - math.pi, 0, abs_tol=1e-9
    )


def test_from_msg_is_update(snapshots):
    s = snapshots[2]
    a = Explorer(ExplorerConfig(policy="greedy")).update(s.grid, s.resolution_m, s.origin, s.pose)
    b = Explorer(ExplorerConfig(policy="greedy")).from_msg(_msg(s.grid, s.resolution_m, s.origin), s.pose)
    assert a.goal == pytest.approx(b.goal) and np.allclose(a.path, b.path)


def test_commitment_until_reached(snapshots):
    s = snapshots[2]
    ex = Explorer(ExplorerConfig(policy="stour"))
    first = ex.update(s.grid, s.resolution_m, s.origin, s.pose)
    again = ex.update(s.grid, s.resolution_m, s.origin, s.pose)
    assert (first.reason, again.reason) == ("frontier", "committed")
    assert again.goal == first.goal
    # at the goal the decision is over: the policy chooses again
    at_goal = (first.goal[0], first.goal[1], first.goal[2])
    after = ex.update(s.grid, s.resolution_m, s.origin, at_goal)
    assert after.reason == "frontier"


def test_commitment_ends_after_new_area(snapshots):
    ex = Explorer(ExplorerConfig(policy="greedy", replan_area_m2=1.0))
    a, b = snapshots[1], snapshots[-1]
    ex.update(a.grid, a.resolution_m, a.origin, a.pose)
    new_m2 = (np.count_nonzero(b.grid >= 0) - np.count_nonzero(a.grid >= 0)) * 0.05**2
    assert new_m2 > 1.0
    assert ex.update(b.grid, b.resolution_m, b.origin, a.pose).reason == "frontier"


def test_report_failure_blacklists_near_the_goal_and_expires_when_the_map_changes(snapshots):
    s = snapshots[2]
    cfg = ExplorerConfig(policy="greedy", blacklist_radius_m=0.5)
    ex = Explorer(cfg)
    first = ex.update(s.grid, s.resolution_m, s.origin, s.pose)
    ex.report_failure(first.goal[:2])
    assert ex.current_goal is None
    second = ex.update(s.grid, s.resolution_m, s.origin, s.pose)
    assert second.reason == "frontier" and not second.done
    assert math.dist(second.goal[:2], first.goal[:2]) > 0.5 - 0.0625
    assert ex.blacklist == [first.goal[:2]]
    # the map near the entry changes (its unknown cells become known): the entry is dropped
    g = s.grid.copy()
    r, c = int((first.goal[1] - s.origin[1]) / 0.05), int((first.goal[0] - s.origin[0]) / 0.05)
    patch = g[r - 20 : r + 21, c - 20 : c + 21]
    patch[patch < 0] = 0
    ex.update(g, s.resolution_m, s.origin, s.pose)
    assert ex.blacklist == []


def test_a_blacklisted_goal_does_not_end_exploration(snapshots):
    """Issue 27: one failure blacklists the cells near its goal, never the whole frontier."""
    s = snapshots[2]
    ex = Explorer(ExplorerConfig(policy="greedy", blacklist_radius_m=0.3))
    before = ex.update(s.grid, s.resolution_m, s.origin, s.pose)
    for _ in range(3):
        ex.report_failure()
        r = ex.update(s.grid, s.resolution_m, s.origin, s.pose)
        assert not r.done
    assert r.n_frontier_cells > before.n_frontier_cells // 2


def test_done_in_an_explored_room_and_return_to_init(closed_room):
    ex = Explorer(ExplorerConfig(policy="greedy", return_to_init=True))
    start = (0.6, 0.6, 0.0)
    r = ex.update(closed_room, 0.05, (0.0, 0.0, 0.0), start)
    assert r.done and r.reason == "explored" and r.goal is None
    assert r.explored_area_m2 == pytest.approx(40 * 60 * 0.05**2)
    away = (2.4, 1.4, 1.0)
    back = ex.update(closed_room, 0.05, (0.0, 0.0, 0.0), away)
    assert back.done and back.reason == "return_to_init" and back.goal == start
    assert np.allclose(back.path[-1], (0.59375, 0.59375), atol=0.04)
    home = ex.update(closed_room, 0.05, (0.0, 0.0, 0.0), (0.65, 0.6, 0.0))
    assert home.done and home.goal is None and home.reason == "explored"


def test_no_reachable_frontier(closed_room):
    """Unknown space behind a closed wall is a frontier no robot can reach: done, and said so."""
    g = np.full((44, 100), -1, dtype=np.int8)
    g[:, :64] = closed_room
    g[10:30, 66:80] = 0  # free cells next to unknown ones, beyond the wall
    r = Explorer(ExplorerConfig(policy="stour")).update(g, 0.05, (0.0, 0.0, 0.0), (0.6, 0.6, 0.0))
    assert r.done and r.reason == "no_reachable_frontier" and r.n_frontier_cells == 0


def test_free_cell_on_the_map_edge_is_a_frontier():
    g = np.full((40, 40), 100, dtype=np.int8)
    g[2:38, 2:] = 0  # open to the east edge of the map
    r = Explorer(ExplorerConfig(policy="greedy")).update(g, 0.05, (0.0, 0.0, 0.0), (0.5, 1.0, 0.0))
    assert not r.done and r.goal[0] > 1.7
    check_goal(r, g, 0.05, (0.0, 0.0, 0.0))


def test_a_float32_resolution_gives_the_same_goal(snapshots):
    """nav_msgs/MapMetaData carries the resolution as float32 (0.05 -> 0.0500000007)."""
    s = snapshots[1]
    a = Explorer(ExplorerConfig(policy="greedy")).update(s.grid, 0.05, s.origin, s.pose)
    b = Explorer(ExplorerConfig(policy="greedy")).update(s.grid, float(np.float32(0.05)), s.origin, s.pose)
    assert a.goal == pytest.approx(b.goal, abs=1e-6)


def test_resample_is_conservative():
    occ = np.zeros((5, 5), dtype=bool)
    free = np.ones((5, 5), dtype=bool)
    occ[1, 1], free[1, 1] = True, False  # fine cell (1, 1): 0.05..0.10 m, in coarse cells 0 and 1
    b = resample_belief(occ, free, 0.05, 0.0625)
    assert b.shape == (4, 4)
    assert (b[:2, :2] == 1).all() and (b[2:, :] == 0).all() and (b[:, 2:] == 0).all()


def test_a_policy_that_reads_the_true_map_is_refused():
    with pytest.raises(ConfigError, match="ptour"):
        Explorer(ExplorerConfig(policy="ptour"))
    with pytest.raises(ConfigError, match="unknown policy 'nope'"):
        Explorer(ExplorerConfig(policy="nope"))


@pytest.mark.parametrize(
    "grid, res, origin, pose, error, match",
    [
        (np.zeros((10, 10), dtype=np.float32), 0.05, (0, 0, 0), (0.2, 0.2, 0), MapError, "integers"),
        (np.full((10, 10), 120, dtype=np.int16), 0.05, (0, 0, 0), (0.2, 0.2, 0), MapError, "-1..100"),
        (np.zeros(10, dtype=np.int8), 0.05, (0, 0, 0), (0.2, 0.2, 0), MapError, "2-D"),
        ([[0, 0], [0, 0]], 0.05, (0, 0, 0), (0.02, 0.02, 0), MapError, "numpy array"),
        (np.zeros((10, 10), dtype=np.int8), float("nan"), (0, 0, 0), (0.2, 0.2, 0), MapError, "resolution"),
        (np.zeros((10, 10), dtype=np.int8), -0.05, (0, 0, 0), (0.2, 0.2, 0), MapError, "resolution"),
        (np.zeros((10, 10), dtype=np.int8), 0.05, (0, float("nan"), 0), (0.2, 0.2, 0), ConfigError, "origin"),
        (np.zeros((10, 10), dtype=np.int8), 0.05, (0, 0, 0), (0.2, 0.2), ConfigError, "robot_pose"),
        (np.zeros((10, 10), dtype=np.int8), 0.05, (0, 0, 0), (0.6, 0.2, 0), PoseError, "outside the map"),
        (
            np.full((10, 10), 100, dtype=np.int8),
            0.05,
            (0, 0, 0),
            (0.2, 0.2, 0),
            PoseError,
            "inside an obstacle",
        ),
    ],
)
def test_bad_input_is_one_clear_error(grid, res, origin, pose, error, match):
    with pytest.raises(error, match=match):
        Explorer(ExplorerConfig(policy="greedy")).update(grid, res, origin, pose)


def test_grid_size_not_matching_its_metadata():
    msg = _msg(np.zeros((10, 12), dtype=np.int8), 0.05, (0.0, 0.0, 0.0))
    msg.info.width = 13
    with pytest.raises(MapError, match="does not match its metadata: .* 13 x 10 = 130 cells, data has 120"):
        grid_from_msg(msg)
    with pytest.raises(MapError, match="not an OccupancyGrid"):
        grid_from_msg(SimpleNamespace(data=[0]))


def test_pose_where_the_robot_fits_nowhere():
    g = np.full((40, 40), 100, dtype=np.int8)
    g[20, 20] = 0  # one free cell: no 0.15 m disc fits
    with pytest.raises(PoseError, match="fits on no known free cell"):
        Explorer(ExplorerConfig(policy="greedy")).update(g, 0.05, (0, 0, 0), (1.02, 1.02, 0))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"free_thresh": 70}, "below occupied_thresh"),
        ({"robot_radius_m": 0.0}, "robot_radius_m"),
        ({"replan_area_m2": -1.0}, "replan_area_m2"),
        ({"policy_kwargs": {"nope": 1}}, "no option"),
    ],
)
def test_bad_config(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        Explorer(ExplorerConfig(policy="greedy", **kwargs))


def test_live_map_says_what_only_the_simulator_has():
    from frontier4d.robot.livemap import LiveMap

    live = LiveMap(ExplorerConfig().env_config())
    assert live.unwrapped is live and live.last_goal_rc is None
    assert getattr(live.sim, "reachable_free", None) is None  # an AttributeError for getattr's default
    with pytest.raises(ConfigError, match="sim.reachable_free, which only the simulator has"):
        live.sim.reachable_free  # noqa: B018
    with pytest.raises(ConfigError, match="env.episode_trace"):
        live.episode_trace  # noqa: B018


@pytest.mark.parametrize("policy", ["random", "tour", "dtour", "ctour", "weight"])
def test_every_robot_policy_answers(snapshots, policy):
    s = snapshots[3]
    r = Explorer(ExplorerConfig(policy=policy)).update(s.grid, s.resolution_m, s.origin, s.pose)
    assert r.reason == "frontier" and r.policy == policy
    check_goal(r, s.grid, s.resolution_m, s.origin)


def test_a_committed_goal_is_dropped_when_an_obstacle_appears_next_to_it(snapshots):
    s = snapshots[2]
    ex = Explorer(ExplorerConfig(policy="greedy"))
    first = ex.update(s.grid, s.resolution_m, s.origin, s.pose)
    g = s.grid.copy()
    r, c = int((first.goal[1] - s.origin[1]) / 0.05), int((first.goal[0] - s.origin[0]) / 0.05)
    g[r + 2, c] = 100  # 0.1 m from the goal: closer than the robot's radius
    again = ex.update(g, s.resolution_m, s.origin, s.pose)
    assert again.reason == "frontier" and again.goal != first.goal
    check_goal(again, g, s.resolution_m, s.origin)


def test_a_committed_goal_survives_a_grown_map(snapshots):
    """SLAM maps grow: a new origin (by whole 0.05 m cells) keeps the goal, its path ends at it."""
    s = snapshots[2]
    ex = Explorer(ExplorerConfig(policy="greedy"))
    first = ex.update(s.grid, s.resolution_m, s.origin, s.pose)
    grown = np.full((s.grid.shape[0] + 7, s.grid.shape[1] + 3), -1, dtype=np.int8)
    grown[7:, 3:] = s.grid
    origin = (s.origin[0] - 3 * 0.05, s.origin[1] - 7 * 0.05, 0.0)
    again = ex.update(grown, s.resolution_m, origin, s.pose)
    assert again.reason == "committed" and again.goal == first.goal
    check_goal(again, grown, s.resolution_m, origin)


def test_a_failed_return_to_init_ends_the_run(closed_room):
    ex = Explorer(ExplorerConfig(policy="greedy", return_to_init=True))
    start = (0.6, 0.6, 0.0)
    ex.update(closed_room, 0.05, (0.0, 0.0, 0.0), start)
    back = ex.update(closed_room, 0.05, (0.0, 0.0, 0.0), (2.4, 1.4, 1.0))
    assert back.reason == "return_to_init"
    ex.report_failure(back.goal[:2])
    again = ex.update(closed_room, 0.05, (0.0, 0.0, 0.0), (2.4, 1.4, 1.0))
    assert again.done and again.goal is None and again.reason == "explored" and ex.blacklist == []


def test_a_refused_first_pose_is_not_the_start(closed_room):
    g = np.full((44, 120), 100, dtype=np.int8)
    g[:, :64] = closed_room
    g[20:22, 100:102] = 0  # a walled-in free pocket, 2 m from the room, too small for the robot
    ex = Explorer(ExplorerConfig(policy="greedy", return_to_init=True))
    with pytest.raises(PoseError):
        ex.update(g, 0.05, (0.0, 0.0, 0.0), (5.05, 1.05, 0.0))
    ex.update(g, 0.05, (0.0, 0.0, 0.0), (0.6, 0.6, 0.0))
    back = ex.update(g, 0.05, (0.0, 0.0, 0.0), (1.5, 1.0, 0.0))
    assert back.reason == "return_to_init" and back.goal == (0.6, 0.6, 0.0)


def test_return_to_init_goal_is_clear_when_the_start_is_not(closed_room):
    ex = Explorer(ExplorerConfig(policy="greedy", return_to_init=True))
    start = (0.61, 0.57, 0.5)
    ex.update(closed_room, 0.05, (0.0, 0.0, 0.0), start)
    back = ex.update(closed_room, 0.05, (0.0, 0.0, 0.0), (2.4, 1.4, 1.0))
    assert back.goal == start and np.allclose(back.path[-1], start[:2])
    check_goal(back, closed_room, 0.05, (0.0, 0.0, 0.0))
    g = closed_room.copy()
    g[11, 12] = 100  # an obstacle where the robot started
    moved = ex.update(g, 0.05, (0.0, 0.0, 0.0), (2.4, 1.4, 1.0))
    assert moved.reason == "return_to_init" and moved.goal != start
    assert math.dist(moved.goal[:2], start[:2]) <= 0.5 and moved.goal[2] == start[2]
    check_goal(moved, g, 0.05, (0.0, 0.0, 0.0))


def test_state_config_reaches_the_state(snapshots):
    from frontier4d.config import StateConfig

    s = snapshots[2]
    base = Explorer(ExplorerConfig(policy="greedy")).update(s.grid, s.resolution_m, s.origin, s.pose)
    big = StateConfig(min_frontier_cells=10_000)  # no frontier group is that large
    r = Explorer(ExplorerConfig(policy="greedy", state=big)).update(s.grid, s.resolution_m, s.origin, s.pose)
    assert base.n_frontier_cells > 0 and r.n_frontier_cells == 0 and r.done
    with pytest.raises(ConfigError, match="ExplorerConfig.state must be a StateConfig"):
        Explorer(ExplorerConfig(state={"min_frontier_cells": 3}))


def test_a_frontier_the_robot_stands_at_is_set_aside(snapshots):
    """A robot at its goal, facing it, whose frontier is still on the map, cannot see it from there: the
    same goal again would be driven to without end (it did on a real lab map). The explorer sets that
    frontier aside and answers another goal (or done), never one the robot already stands at."""
    s = snapshots[2]
    ex = Explorer(ExplorerConfig(policy="greedy"))
    first = ex.update(s.grid, s.resolution_m, s.origin, s.pose)
    assert first.reason == "frontier"
    ex.reset()
    again = ex.update(s.grid, s.resolution_m, s.origin, first.goal)  # the same map, the robot at the goal
    moved = None if again.goal is None else math.dist(again.goal[:2], first.goal[:2])
    assert moved is None or moved > 0.3
    assert again.reason in ("frontier", "no_reachable_frontier") and len(ex.blacklist) >= 1
