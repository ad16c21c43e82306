"""The team simulator and its starts: one robot is the single-robot env bit for bit, robots never overlap,
blocked steps wait, the team's explored ratio is a true count, maps merge on contact."""

from __future__ import annotations

import math

import numpy as np
import pytest

from frontier4d.config import EnvConfig, SimConfig
from frontier4d.env import ExploreEnv
from frontier4d.errors import ActionError, PoseError
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.maps import OccupancyMap
from frontier4d.team import TeamExploreEnv, TeamSimulator, merge_beliefs, team_start_poses

NOISELESS = SimConfig(laser_noise_sigma_m=0.0)


def corridor() -> OccupancyMap:
    """A 0.75 m wide, 5 m long corridor (12 x 80 free cells)."""
    g = np.ones((20, 90), dtype=np.uint8)
    g[4:16, 5:85] = 0
    return OccupancyMap(g, 1 / 16, name="corridor")


def _rollout(env, pose, choose=lambda obs: 0):
    obs, info = env.reset(seed=3, options={"start_pose": pose})
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(choose(obs))
        done = term or trunc
    return info


def test_team_of_one_is_the_single_robot_env_bit_for_bit(two_rooms):
    pose = (1.0, 1.2, 0.3)
    single = ExploreEnv(maps=[two_rooms], config=EnvConfig(max_points=2048))
    team = TeamExploreEnv(maps=[two_rooms], config=EnvConfig(max_points=2048), robots=1)
    a, b = _rollout(single, pose), _rollout(team, pose)
    assert b["makespan_m"] == a["path_at_goal_m"] is not None
    assert b["decisions"] == a["decisions"] and b["steps"] == a["steps"]
    assert np.array_equal(np.asarray(team.team.sims[0].trajectory), np.asarray(single.sim.trajectory))
    assert np.array_equal(team.team.sims[0].belief, single.sim.belief)


def test_four_robots_never_overlap_and_count_the_team_map(two_rooms):
    env = TeamExploreEnv(maps=[two_rooms], config=EnvConfig(max_points=2048), robots=4)
    info = _rollout(env, (1.0, 1.2, 0.3))
    assert info["makespan_m"] is not None and info["contacts"] == 0
    xy = env.episode_trace().positions  # [T, K, 2]
    gaps = np.hypot(*(xy[:, :, None, :] - xy[:, None, :, :]).transpose(3, 0, 1, 2))
    iu = np.triu_indices(4, 1)
    assert gaps[:, iu[0], iu[1]].min() >= 2 * env.config.sim.robot_radius_m - 1e-9
    team = env.team
    known = np.count_nonzero((team.team_belief == FREE) & team.explorable)
    assert team.explored_ratio() == known / np.count_nonzero(team.explorable)
    assert team.known_free_cells() == np.count_nonzero(team.team_belief == FREE)
    assert info["team_path_m"] >= info["makespan_m"]
    assert all(s.belief is team.team_belief for s in team.sims)  # one shared map


def test_a_teammate_blocks_a_forward_step_and_the_robot_waits():
    team = TeamSimulator(corridor(), NOISELESS, [np.random.default_rng(i) for i in range(2)])
    team.reset([(1.0, 0.6, 0.0), (1.5, 0.6, math.pi)])  # 0.5 m apart, facing each other
    before = team.positions()
    out = team.step(["F", None])
    assert out.blocked == [True, False] and out.results[0] is None
    assert np.array_equal(team.positions(), before) and team.sims[0].steps == 0
    out = team.step(["+", "F"])  # a turn is never blocked; robot 1's step is blocked too
    assert out.blocked == [False, True] and team.sims[0].steps == 1
    assert team.blocked_ticks == [1, 1] and team.contacts == 0
    with pytest.raises(ActionError, match="unknown command"):
        team.step(["X", None])
    with pytest.raises(ActionError, match="one command per robot"):
        team.step(["F"])


def test_robots_too_close_or_apart_are_refused(two_rooms):
    team = TeamSimulator(two_rooms, NOISELESS, [np.random.default_rng(i) for i in range(2)])
    with pytest.raises(PoseError, match="closer than two robot radii"):
        team.reset([(1.0, 1.0, 0.0), (1.2, 1.0, 0.0)])
    with pytest.raises(PoseError, match="needs 2 start poses"):
        team.reset([(1.0, 1.0, 0.0)])


def test_communication_range_keeps_maps_apart_until_contact():
    team = TeamSimulator(
        corridor(), NOISELESS, [np.random.default_rng(i) for i in range(2)], comm_range_m=1.0
    )
    team.reset([(0.6, 0.6, 0.0), (4.6, 0.6, math.pi)])  # 4 m apart: out of range
    a, b = team.sims[0].belief, team.sims[1].belief
    assert a is not b and not np.array_equal(a, b)
    assert np.array_equal(team.team_belief, merge_beliefs(a, b))
    for _ in range(40):
        team.step(["F", "F"])
    gap = float(np.hypot(*(team.positions()[0] - team.positions()[1])))
    assert gap <= 1.0 and np.array_equal(team.sims[0].belief, team.sims[1].belief)
    assert team.contacts == 0


def test_merge_rule():
    a = np.array([UNKNOWN, FREE, FREE, OCCUPIED], dtype=np.uint8)
    b = np.array([FREE, UNKNOWN, OCCUPIED, UNKNOWN], dtype=np.uint8)
    assert merge_beliefs(a, b).tolist() == [FREE, FREE, OCCUPIED, OCCUPIED]


def test_team_starts_are_nested_near_the_base_and_apart(two_rooms):
    base = (1.5, 1.5, 0.2)
    four = team_start_poses(two_rooms, SimConfig(), base, 4, np.random.default_rng(7))
    three = team_start_poses(two_rooms, SimConfig(), base, 3, np.random.default_rng(7))
    assert four[:3] == three and four[0] == base
    xy = np.array([p[:2] for p in four])
    assert np.hypot(*(xy - xy[0]).T).max() <= 1.5
    d = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))[np.triu_indices(4, 1)]
    assert d.min() >= 0.4 - 1e-9  # two radii + 0.1 m
    TeamSimulator(two_rooms, SimConfig(), [np.random.default_rng(i) for i in range(4)]).reset(four)


def test_no_room_for_the_team_is_one_error(closet):
    with pytest.raises(PoseError, match="no room for 8 robots"):
        team_start_poses(closet, SimConfig(), (0.5, 0.5, 0.0), 8, np.random.default_rng(0))


def test_planning_maps_mark_the_teammates_where_they_stand():
    team = TeamSimulator(corridor(), NOISELESS, [np.random.default_rng(i) for i in range(2)])
    team.reset([(1.0, 0.6, 0.0), (2.0, 0.6, 0.0)])
    old = team.sims[1].robot_cell
    assert team.planning_belief(0)[old] == OCCUPIED and team.team_belief[old] == FREE
    assert team.planning_belief(1)[old] == FREE  # a robot's own disc is not an obstacle to it
    for _ in range(3):
        team.step([None, "F"])
    new = team.sims[1].robot_cell
    plan = team.planning_belief(0)
    assert plan[new] == OCCUPIED and plan[old] == FREE
    marked = plan != team.team_belief
    assert (plan[marked] == OCCUPIED).all() and np.hypot(*(np.argwhere(marked) - new).T).max() <= 2.5
    assert team.robot(0).belief is plan
