"""Team planners: the min-max split is exact, a team of one is the single robot's planner, coordination
sends robots apart."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from frontier4d.config import EnvConfig
from frontier4d.errors import ConfigError
from frontier4d.team import TeamExploreEnv
from frontier4d.team.env import WAIT
from frontier4d.team.planners import (
    REMOVED_TEAM_TOUR_OPTIONS,
    CoordinatedGreedyPolicy,
    make_team_policy,
    minmax_split,
    subset_costs,
)


def _brute_force(d0: np.ndarray, dd: np.ndarray) -> float:
    """Every assignment of stops to robots, every order: the least longest open tour (robot 0 non-empty)."""
    k, s = d0.shape
    best = np.inf
    for owner in itertools.product(range(k), repeat=s):
        if 0 not in owner:
            continue
        longest = 0.0
        for r in range(k):
            mine = [i for i in range(s) if owner[i] == r]
            if not mine:
                continue
            tour = min(
                d0[r, p[0]] + sum(dd[a, b] for a, b in zip(p, p[1:], strict=False))
                for p in itertools.permutations(mine)
            )
            longest = max(longest, tour)
        best = min(best, longest)
    return best


@pytest.mark.parametrize("seed", range(4))
def test_minmax_split_is_exact(seed: int) -> None:
    rng = np.random.default_rng(seed)
    k, s = 3, 5
    pts = rng.uniform(0, 10, (s, 2))
    robots = rng.uniform(0, 10, (k, 2))
    dd = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
    d0 = np.hypot(*(robots[:, None] - pts[None]).transpose(2, 0, 1))
    hk = np.stack([subset_costs(d, dd)[0] for d in d0])
    longest, mine = minmax_split(hk)
    assert longest == pytest.approx(_brute_force(d0, dd))
    assert mine != 0 and hk[0, mine] <= longest + 1e-9


def _run(env, policy, pose):
    obs, info = env.reset(seed=1, options={"start_pose": pose})
    policy.reset(env, seed=0)
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(policy.act(obs))
        done = term or trunc
    return info


def test_team_of_one_team_tour_is_stour(two_rooms):
    cfg = EnvConfig(max_points=2048)
    runs = []
    for name in ("stour", "team_tour"):
        env = TeamExploreEnv(maps=[two_rooms], config=cfg, robots=1)
        runs.append((_run(env, make_team_policy(name), (1.0, 1.2, 0.3)), env.team.sims[0].trajectory))
    assert runs[0][0]["makespan_m"] == runs[1][0]["makespan_m"] and runs[0][1] == runs[1][1]


@pytest.mark.parametrize("name", ["coord_greedy", "team_tour", "greedy"])
def test_three_robots_explore_without_contact(two_rooms, name):
    env = TeamExploreEnv(maps=[two_rooms], config=EnvConfig(max_points=2048), robots=3)
    info = _run(env, make_team_policy(name), (1.0, 1.2, 0.3))
    assert info["makespan_m"] is not None and info["contacts"] == 0
    assert info["makespan_m"] <= info["team_path_m"]


def test_coordinated_greedy_avoids_a_teammates_goal(two_rooms):
    env = TeamExploreEnv(maps=[two_rooms], config=EnvConfig(max_points=2048), robots=2)
    obs, _ = env.reset(seed=0, options={"start_poses": [(1.0, 1.5, 0.0), (1.0, 2.0, 0.0)]})
    greedy = make_team_policy("greedy")
    greedy.reset(env)
    a = greedy.act(obs)  # robot 0: its nearest frontier
    obs, *_ = env.step(a)
    assert env.current_robot == 1
    goal0 = np.asarray(env.team_goals()[0])
    gaps = {}
    for name in ("greedy", "coord_greedy"):
        pol = make_team_policy(name)
        pol.reset(env)
        gaps[name] = np.hypot(*(env.state.cells[pol.act(obs)] - goal0)) * env.state.resolution_m
    assert gaps["greedy"] < 1.0 < gaps["coord_greedy"], gaps  # greedy follows robot 0, coord_greedy not


def test_bad_planner_options_are_one_error():
    with pytest.raises(ConfigError, match="discount_m"):
        CoordinatedGreedyPolicy(discount_m=-1)
    with pytest.raises(ConfigError, match="team_tour"):
        make_team_policy("team_tour", nonsense=1)
    with pytest.raises(ConfigError, match="needs reset"):
        make_team_policy("team_tour").act({})


def test_team_decision_bench_reports_times():
    from frontier4d.team.bench import bench_team_decision

    out = bench_team_decision("generated:1:small", robots=2, policy="team_tour", decisions=3)
    assert out["decisions"] == 3 and out["robots"] == 2
    assert 0 < out["decision_ms"]["median"] <= out["decision_ms"]["max"]
    # each figure is rounded to 0.001 ms, so the sum of two maxima may fall short by up to 0.001
    assert out["decision_ms"]["max"] <= out["cloud_ms"]["max"] + out["planner_ms"]["max"] + 1.001e-3


def test_a_robot_behind_its_teammate_yields(two_rooms):
    """Robot 0 by the door drives to it; robot 1 in the far corner, for which the door's every stop is
    farther than for robot 0 on its way, waits with ``yield_m`` and drives without."""
    env = TeamExploreEnv(maps=[two_rooms], config=EnvConfig(max_points=2048), robots=2)
    obs, _ = env.reset(seed=0, options={"start_poses": [(2.4, 1.55, 0.0), (0.6, 0.6, 0.0)]})
    yielding = make_team_policy("team_tour", yield_m=0.5)
    yielding.reset(env)
    obs, *_ = env.step(yielding.act(obs))
    assert env.current_robot == 1 and env.team_goals()[0] is not None
    plain = make_team_policy("team_tour")
    plain.reset(env)
    assert yielding.act(obs) == WAIT and 0 <= plain.act(obs) < env.state.n_frontier
    env._in_way[1] = True  # had it stood in robot 0's way while waiting, it would drive now
    assert yielding.act(obs) == plain.act(obs)
    env._in_way[1] = False
    info = _run(env, yielding, (1.0, 1.2, 0.3))
    assert info["makespan_m"] is not None and info["contacts"] == 0


def test_a_yield_no_teammate_can_beat_is_the_plain_tour(two_rooms):
    runs = []
    for kw in ({}, {"yield_m": 1e9}):
        env = TeamExploreEnv(maps=[two_rooms], config=EnvConfig(max_points=2048), robots=3)
        info = _run(env, make_team_policy("team_tour", **kw), (1.0, 1.2, 0.3))
        runs.append((info["makespan_m"], [s.trajectory for s in env.team.sims]))
    assert runs[0] == runs[1]
    with pytest.raises(ConfigError, match="yield_m"):
        make_team_policy("team_tour", yield_m=-1.0)


@pytest.mark.parametrize("name", ["team_tour", "yield_tour"])
def test_a_removed_team_tour_option_is_one_error_naming_it(name):
    for key in REMOVED_TEAM_TOUR_OPTIONS:
        with pytest.raises(ConfigError, match=f"policy {name}: the option '{key}' was removed"):
            make_team_policy(name, **{key: False})
