"""The team's Gymnasium and PettingZoo environments pass their API checkers and are reproducible."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from frontier4d.config import EnvConfig
from frontier4d.errors import ActionError, ConfigError
from frontier4d.planning import DecisionResult
from frontier4d.team import TeamConfig, TeamExploreEnv
from frontier4d.team.env import TEAM_ROWS, TEAMMATE, TEAMMATE_GOAL, WAIT


def _env(two_rooms, **kw):
    return TeamExploreEnv(maps=[two_rooms], config=EnvConfig(max_points=2048), **kw)


def test_gymnasium_check_env(two_rooms):
    env = _env(two_rooms, robots=3)
    check_env(env, skip_render_check=True)
    made = gym.make(
        "frontier4d/TeamExplore-v0", maps=[two_rooms], robots=2, config=EnvConfig(max_points=2048)
    )
    assert isinstance(made.unwrapped, TeamExploreEnv)


@pytest.mark.filterwarnings("ignore:reset option:frontier4d.errors.Frontier4DWarning")
def test_pettingzoo_api_test(two_rooms):
    from pettingzoo.test import api_test

    from frontier4d.team.pettingzoo_env import TeamExploreAEC

    api_test(TeamExploreAEC(maps=[two_rooms], config=EnvConfig(max_points=2048), robots=3), num_cycles=60)


def test_every_robot_decides_first_and_sees_its_teammates(two_rooms):
    env = _env(two_rooms, robots=3)
    obs, info = env.reset(seed=2, options={"start_pose": (1.0, 1.2, 0.3)})
    seen = [info["robot"]]
    for _ in range(2):
        assert env.action_masks().sum() == obs["frontier_mask"].sum() > 0
        obs, _, _, _, info = env.step(int(np.flatnonzero(env.action_masks())[0]))
        seen.append(info["robot"])
    assert seen == [0, 1, 2] and env.team.ticks == 0  # nobody moved before every robot had decided
    kinds = obs["team_points"][obs["team_mask"] == 1, 2]
    assert sorted(kinds.tolist()) == [TEAMMATE, TEAMMATE, TEAMMATE_GOAL, TEAMMATE_GOAL]
    assert obs["team_points"].shape == (TEAM_ROWS, 4)


def test_same_seed_same_episode(two_rooms):
    runs = []
    for _ in range(2):
        env = _env(two_rooms, robots=2)
        obs, info = env.reset(seed=11)
        env.action_space.seed(5)
        done, n = False, 0
        while not done and n < 30:
            obs, _, term, trunc, info = env.step(env.action_space.sample())
            done, n = term or trunc, n + 1
        runs.append((np.stack(env.team.positions_per_tick), info["explored_ratio"]))
    assert np.array_equal(runs[0][0], runs[1][0]) and runs[0][1] == runs[1][1]


def test_communication_range_episode(two_rooms):
    env = _env(two_rooms, team=TeamConfig(robots=2, comm_range_m=1.0))
    obs, info = env.reset(seed=0, options={"start_pose": (1.0, 1.2, 0.3)})
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(0)
        done = term or trunc
    assert info["makespan_m"] is not None and info["contacts"] == 0
    assert env.team.sims[0].belief is not env.team.sims[1].belief


def test_bad_inputs_are_one_error(two_rooms):
    with pytest.raises(ConfigError, match="robots must be 1 to 8"):
        _env(two_rooms, robots=9)
    with pytest.raises(ConfigError, match="comm_range_m"):
        TeamConfig(comm_range_m=-1.0).validate()
    env = _env(two_rooms, robots=2)
    with pytest.raises(ConfigError, match="unknown reset option"):
        env.reset(options={"starts": []})
    env.reset(seed=0)
    with pytest.raises(ActionError, match="not a frontier index"):
        env.step(2047)


@pytest.mark.parametrize("group_rule", [False, True])
def test_a_failed_goal_is_blacklisted_by_the_single_robots_rule(two_rooms, monkeypatch, group_rule):
    """The default blacklists the frontier cells within 0.3 m of the goal for the robot that failed (the
    group rule: its whole group); the teammate's frontiers are untouched."""
    rule = dict(blacklist_radius_m=None, blacklist_retry=False, blacklist_block_m=None) if group_rule else {}
    env = TeamExploreEnv(maps=[two_rooms], config=EnvConfig(max_points=2048, **rule), robots=2)
    env.reset(seed=0)
    r, state = env.current_robot, env.state
    goal = tuple(int(v) for v in state.cells[0])
    group = state.frontier_cells[state.frontier_groups == state.frontier_group_of_point[0]]
    assert len(group) > 20  # a frontier longer than the 0.3 m disc
    monkeypatch.setattr(env, "_teammates_in_the_way", lambda robot, g: False)
    failed = DecisionResult("unreachable", 0, 0, 0.0, 0, goal_rc=goal, final_rc=env.robot_cells()[r])
    env._finish(r, failed, goal, group, state.path_to(*goal))
    mask = env._blacklists[r].mask
    covered = np.argwhere(mask)
    if group_rule:
        assert mask[group[:, 0], group[:, 1]].all()
    else:
        hit = mask[group[:, 0], group[:, 1]]
        assert hit.any() and not hit.all()  # the cells near the goal, not the whole group
        assert (np.hypot(*(covered - np.asarray(goal)).T) * two_rooms.resolution_m <= 0.3 + 1e-9).all()
    again = {tuple(c) for c in env._build_state(r).frontier_cells}
    assert goal not in again and not any(tuple(c) in again for c in covered)
    assert env._blacklists[1 - r].mask is None


def test_a_robot_that_waits_stands_still_then_decides_again(two_rooms):
    env = _env(two_rooms, robots=2)
    obs, info = env.reset(seed=0)
    r = info["robot"]
    here = env.team.positions()[r].copy()
    env.step(WAIT)  # the other robot decides next, then the team moves while r waits
    assert env.current_robot != r
    ticks = env.team.ticks
    done = False
    while not done and env.current_robot != r:
        obs, _, term, trunc, info = env.step(int(np.flatnonzero(obs["frontier_mask"])[0]))
        done = term or trunc
        if env.team.ticks <= TeamConfig().idle_recheck_ticks:
            assert (env.team.positions()[r] == here).all()
    assert env.episode_trace().decision_ends["wait"] == 1
    assert done or env.team.ticks >= ticks  # r decides again once its wait is over
    with pytest.raises(ActionError):
        env.step(-2)


def test_a_waiting_robot_in_a_teammates_way_decides_again(two_rooms):
    env = _env(two_rooms, robots=2)
    env.reset(seed=0, options={"start_poses": [(1.0, 1.5, 0.0), (1.4, 1.5, 0.0)]})
    assert env.current_robot == 0
    env.step(int(np.flatnonzero(env.action_masks())[0]))
    assert env.current_robot == 1 and not env.in_the_way(1)
    env.step(WAIT)
    assert not env.ended and env._waiting[1]
    env._release_blockers([True, False])  # robot 0's step was refused, robot 1 0.4 m ahead of it
    assert env.in_the_way(1) and not env._waiting[1] and env._idle_until[1] == env.team.ticks
    far = _env(two_rooms, robots=2)
    far.reset(seed=0, options={"start_poses": [(0.6, 0.6, 0.0), (2.4, 2.4, 0.0)]})
    far.step(int(np.flatnonzero(far.action_masks())[0]))
    far.step(WAIT)
    assert far._waiting[1] and float(np.hypot(*np.subtract(*far.team.positions()))) > 1.0
    far._release_blockers([True, False])  # far apart: robot 1 refused nothing
    assert not far.in_the_way(1) and far._waiting[1]
