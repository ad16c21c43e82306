"""Commitment of the tour to the previous decision's goal (``TourConfig.commit_m``): the env's memory of its
last goal, the stop rows and costs it changes, the per-row tour channel, and the ``ctour`` policy."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from frontier4d.env import ExploreEnv
from frontier4d.errors import ActionError, ConfigError
from frontier4d.nets import NetConfig, TourChannel
from frontier4d.planning.deadends import dead_end_groups
from frontier4d.planning.tours import (
    TourConfig,
    choose_tour_row,
    row_costs,
    tour_cost_rows,
    tour_costs_and_choice,
    tour_stops,
)
from frontier4d.policies import make_policy
from frontier4d.policies.dgcnn import channel_tour_config, decision_inputs
from frontier4d.policies.tour import CTOUR_CONFIG, DTOUR_CONFIG


@pytest.fixture(scope="module")
def env_obs(dtour_env):
    """An env 22 dtour decisions in (4 frontier groups; see tests/nets/test_tour_channel.py)."""
    return dtour_env("generated:5", 4, 22)


def _big_group_far_row(st) -> tuple[int, int]:
    """(a frontier row of the largest group that is not the group's nearest row, that group)."""
    nf = st.n_frontier
    group = st.frontier_group_of_point[:nf]
    g = int(np.bincount(group).argmax())
    rows = np.flatnonzero(group == g)
    return int(rows[len(rows) // 2]), g


def test_env_remembers_the_last_goal_cell() -> None:
    env = ExploreEnv(maps=["generated:5"])
    with pytest.raises(ActionError, match="reset"):
        env.last_goal_rc  # noqa: B018
    obs, _ = env.reset(seed=1)
    assert env.last_goal_rc is None
    goal = tuple(int(v) for v in env.state.cells[3])
    env.step(3)
    assert env.last_goal_rc == goal
    env.reset(seed=1)
    assert env.last_goal_rc is None


def test_row_costs_favour_the_rows_near_the_previous_goal(env_obs) -> None:
    env, _ = env_obs
    st = env.unwrapped.state
    d = st.points[: st.n_frontier, 3].astype(np.float64)
    far, _ = _big_group_far_row(st)
    goal = tuple(int(v) for v in st.cells[far])
    cfg = TourConfig(commit_m=1.5, commit_radius_m=0.5)
    cost = row_costs(st, cfg, goal)
    dist = np.hypot(*(st.cells[: st.n_frontier] - np.array(goal)).T) / 16.0
    np.testing.assert_array_equal(cost, np.where(dist < 0.5, d - 1.5, d))
    assert cost[far] == d[far] - 1.5
    # no memory, or no commitment: the plain distances
    np.testing.assert_array_equal(row_costs(st, cfg, None), d)
    np.testing.assert_array_equal(row_costs(st, TourConfig(), goal), d)


def test_commitment_moves_a_groups_stop_to_the_previous_goal(env_obs) -> None:
    env, _ = env_obs
    st = env.unwrapped.state
    far, g = _big_group_far_row(st)
    goal = tuple(int(v) for v in st.cells[far])
    group = st.frontier_group_of_point[: st.n_frontier]
    plain = tour_stops(st, TourConfig(k=14))
    assert np.all(np.diff(st.points[plain, 3]) >= 0)  # nearest first, one row per group
    committed = tour_stops(st, TourConfig(k=14, commit_m=20.0), prev_goal=goal)
    assert len(committed) == len(plain)
    stop = committed[group[committed] == g]
    assert len(stop) == 1 and stop[0] != plain[group[plain] == g][0]
    # the stop is the cheapest row of the group: near the goal, the nearest of those
    near = np.flatnonzero((group == g) & (np.hypot(*(st.cells[: st.n_frontier] - np.array(goal)).T) < 8))
    assert stop[0] == near[np.argmin(st.points[near, 3])]
    assert committed[0] == stop[0]  # 20 m nearer: the cheapest stop of all
    # and the tour goes there
    assert choose_tour_row(st, TourConfig(commit_m=20.0), prev_goal=goal) == stop[0]


def test_committed_channel_is_per_row_and_zero_on_the_choice(env_obs) -> None:
    env, _ = env_obs
    u = env.unwrapped
    st = u.state
    closed = dead_end_groups(u.sim.belief, st, DTOUR_CONFIG)
    far, _ = _big_group_far_row(st)
    goal = tuple(int(v) for v in st.cells[far])
    cfg = dataclasses.replace(DTOUR_CONFIG, commit_m=1.0)
    rows, choice = tour_costs_and_choice(st, cfg, closed, goal)
    np.testing.assert_array_equal(rows, tour_cost_rows(st, cfg, closed, goal))
    assert choice == choose_tour_row(st, cfg, None, closed, goal)
    assert rows[choice] == 0.0 and np.all(rows[np.isfinite(rows)] >= 0.0)
    plain = tour_cost_rows(st, DTOUR_CONFIG, closed)
    group = st.frontier_group_of_point[: st.n_frontier]
    cost = row_costs(st, cfg, goal)
    for gr in np.unique(group[np.isfinite(rows)]):
        sel = group == gr
        # within a group each row carries its extra cost over the group's stop row
        extra = rows[sel] - rows[sel].min()
        np.testing.assert_allclose(extra, cost[sel] - cost[sel].min(), atol=1e-4)
        assert len(np.unique(plain[sel])) == 1  # the plain channel: one value per group
    assert np.array_equal(np.isfinite(rows), np.isfinite(plain))
    # without a previous goal the committed channel only splits the groups by distance
    first, _ = tour_costs_and_choice(st, cfg, closed, None)
    np.testing.assert_array_equal(first == 0.0, (plain == 0.0) & (cost == cost[plain == 0.0].min()))


def test_net_config_picks_the_channel_tour_and_reads_the_env_goal(env_obs) -> None:
    env, _ = env_obs
    u = env.unwrapped
    assert channel_tour_config(NetConfig(tour_channel=TourChannel())) is DTOUR_CONFIG
    assert channel_tour_config(NetConfig(tour_channel=TourChannel("ctour"))) is CTOUR_CONFIG
    _, cost = decision_inputs(env, NetConfig(tour_channel=TourChannel("ctour")))
    closed = dead_end_groups(u.sim.belief, u.state, DTOUR_CONFIG)
    np.testing.assert_array_equal(cost, tour_cost_rows(u.state, CTOUR_CONFIG, closed, u.last_goal_rc))
    assert u.last_goal_rc is not None
    with pytest.raises(ConfigError, match="names the tour 'xtour', which is none of dtour, ctour, stour"):
        channel_tour_config(NetConfig(tour_channel=TourChannel("xtour")))
    with pytest.raises(ConfigError, match="TourChannel.tour must name a tour planner"):
        NetConfig(tour_channel=TourChannel("")).validate()


def test_config_errors() -> None:
    with pytest.raises(ConfigError, match="commit_m must be"):
        make_policy("tour", commit_m=-0.5)
    with pytest.raises(ConfigError, match="commit_radius_m must be"):
        make_policy("ctour", commit_radius_m=0.0)
    with pytest.raises(ConfigError, match="commit_m must be"):
        TourConfig(commit_m=float("inf")).validate()


def test_ctour_is_dtour_committed_and_reproducible(small_env) -> None:
    assert make_policy("ctour").config == dataclasses.replace(DTOUR_CONFIG, commit_m=CTOUR_CONFIG.commit_m)
    assert CTOUR_CONFIG.commit_m > 0

    def episode(name: str) -> tuple[float, list[int]]:
        env = small_env()
        pol = make_policy(name)
        obs, info = env.reset(seed=3)
        pol.reset(env)
        actions = []
        for _ in range(300):
            a = pol.act(obs)
            actions.append(a)
            obs, _, term, trunc, info = env.step(a)
            if term or trunc:
                break
        return info["path_length_m"], actions

    a, b = episode("ctour"), episode("ctour")
    assert a == b and a[0] > 0
    assert episode("ctour") != episode("dtour")  # the commitment changes the episode


def test_dqn_learner_reads_the_committed_channel_off_its_env() -> None:
    from frontier4d.learning.dqn import DQNConfig, DQNLearner
    from frontier4d.nets import get_net_config
    from frontier4d.nets.cloud import tour_channel

    cfg = get_net_config("tour-committed")
    assert channel_tour_config(cfg) is CTOUR_CONFIG and cfg.in_channels == 6
    learner = DQNLearner(cfg, DQNConfig(), seed=0)
    env = ExploreEnv(maps=["generated:1"])
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(0)
    u = env.unwrapped
    closed = dead_end_groups(u.sim.belief, u.state, DTOUR_CONFIG)
    want = tour_channel(tour_cost_rows(u.state, CTOUR_CONFIG, closed, u.last_goal_rc))
    cloud = learner.encode(obs, env)
    np.testing.assert_array_equal(cloud.points[: cloud.n_frontier, 5], want[cloud.rows[: cloud.n_frontier]])
