"""The decision-level environment: Gymnasium contract, determinism, errors, rewards."""

from __future__ import annotations

import math
import pickle
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from frontier4d.config import EnvConfig
from frontier4d.env import ExploreEnv, register_envs
from frontier4d.errors import ActionError
from frontier4d.maps import OccupancyMap


def test_registered_and_check_env(two_rooms: OccupancyMap):
    assert "frontier4d/Explore-v0" in register_envs()
    env = gym.make("frontier4d/Explore-v0", maps=[two_rooms], config=EnvConfig(max_points=2048))
    check_env(env.unwrapped, skip_render_check=True)


def test_import_frontier4d_alone_registers_the_ids():
    # a fresh interpreter: `import frontier4d` is all a Gymnasium user should need, and it loads no
    # environment code until gymnasium.make does
    code = (
        "import sys, gymnasium as gym, frontier4d\n"
        "assert 'frontier4d.env.explore' not in sys.modules\n"
        "env = gym.make('frontier4d/Explore-v0', maps=['generated:1:small'])\n"
        "obs, _ = env.reset(seed=0)\n"
        "print(type(env.unwrapped).__name__, int(obs['frontier_mask'].sum()) > 0)\n"
        "print(type(gym.make('frontier4d/LocalExplore-v0', maps=['generated:1:small']).unwrapped).__name__)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["ExploreEnv", "True", "LocalExploreEnv"]


def test_observation_layout_frontier_first(small_env):
    env = small_env()
    obs, info = env.reset(seed=3)
    assert obs["points"].dtype == np.float32 and obs["points"].shape == (2048, 4)
    nf = int(obs["frontier_mask"].sum())
    nv = int(obs["valid_mask"].sum())
    assert nf == info["n_frontier_points"] > 0 and nv >= nf
    pts = obs["points"]
    assert np.all(pts[:nf, 2] == 1) and np.all(pts[nf:nv, 2] == 0)
    assert np.all(pts[nv:] == 0)
    assert np.all(pts[:nv, 3] >= 0)
    assert env.observation_space.contains(obs)


def test_same_seed_same_rollout(small_env):
    def rollout():
        env = small_env()
        obs, _ = env.reset(seed=11)
        rewards, ratios = [], []
        for _ in range(4):
            a = int(np.argmin(obs["points"][: int(obs["frontier_mask"].sum()), 3]))
            obs, r, term, trunc, info = env.step(a)
            rewards.append(r)
            ratios.append(info["explored_ratio"])
            if term or trunc:
                break
        return rewards, ratios, env.episode_trace().trajectory, obs["points"]

    a, b = rollout(), rollout()
    assert a[0] == b[0] and a[1] == b[1]
    np.testing.assert_array_equal(a[2], b[2])
    np.testing.assert_array_equal(a[3], b[3])


def test_invalid_actions_are_clear_errors(small_env):
    env = small_env()
    obs, info = env.reset(seed=0)
    nf = info["n_frontier_points"]
    for bad in (nf, -1, 10**6):
        with pytest.raises(ActionError, match="not a frontier index"):
            env.step(bad)
    with pytest.raises(ActionError, match="integer"):
        env.step("left")


def test_pinned_start_pose_and_pickle(small_env):
    env = small_env()
    obs, info = env.reset(seed=0, options={"start_pose": (1.5, 1.5, 0.0)})
    assert info["start_pose"].dtype == np.float64
    np.testing.assert_allclose(info["start_pose"], (1.5, 1.5, 0.0), atol=1e-9)
    env2 = pickle.loads(pickle.dumps(env))
    a = int(np.argmin(obs["points"][: info["n_frontier_points"], 3]))
    o1, r1, *_ = env.step(a)
    o2, r2, *_ = env2.step(a)
    assert r1 == r2
    np.testing.assert_array_equal(o1["points"], o2["points"])


def test_greedy_episode_terminates_at_goal(small_env):
    env = small_env()
    obs, info = env.reset(seed=5)
    term = trunc = False
    total = 0.0
    while not (term or trunc):
        a = int(np.argmin(obs["points"][: info["n_frontier_points"], 3]))
        obs, r, term, trunc, info = env.step(a)
        total += r
    assert term and not trunc
    assert info["explored_ratio"] >= 0.95
    assert 0 < info["path_at_goal_m"] < math.inf
    assert info["collisions"] == 0
    assert total > 0
    trace = info["episode_trace"]
    assert trace.decision_points.shape == (info["decisions"], 2)
    assert trace.trajectory.shape == (info["steps"] + 1, 3)
    assert trace.explored_curve[-1, 1] == info["explored_ratio"]
    np.testing.assert_array_equal(env.episode_trace().trajectory, trace.trajectory)
    with pytest.raises(ActionError, match="the episode has ended"):
        env.step(0)  # a finished episode takes no further decision
    assert env.episode_trace().decision_points.shape == (info["decisions"], 2)


def test_vector_env_steps_through_episodes_of_different_lengths(two_rooms: OccupancyMap):
    # the per-step info must stack across envs (no arrays that grow with the episode); the episode
    # trace of a finished episode is kept whole as an object
    envs = gym.make_vec(
        "frontier4d/Explore-v0",
        num_envs=2,
        vectorization_mode="sync",
        maps=[two_rooms],
        config=EnvConfig(max_points=2048, max_decisions=3),
    )
    obs, info = envs.reset(seed=[1, 2])
    ended = np.zeros(2, bool)
    for _ in range(12):
        obs, _r, term, trunc, info = envs.step(np.zeros(2, dtype=np.int64))  # frontier row 0 in each
        done = term | trunc
        if done.any():
            for i in np.flatnonzero(done):
                trace = info["episode_trace"][i]
                assert trace.trajectory.shape[1] == 3 and len(trace.decision_points) == info["decisions"][i]
        ended |= done
    assert ended.all()
    envs.close()


def test_unthreadable_passage_is_stuck_then_blacklisted(data_dir):
    """Regression (HouseExpo c4febc84, seed-0 trial 16 of the paper protocol): a 0.375 m gap the 0.3 m /
    15-degree tracker cannot thread made greedy shuttle for 1500 decisions x 400 commands. Now the decision
    ends "stuck" (exact pose cycle), the cells around the goal are blacklisted (until the map near them
    changes), and the episode finishes."""
    from frontier4d.maps import load_map

    occ = load_map(str(data_dir / "houseexpo/png_100ppm/c4febc84d0497ead45859309bd66ac6a.png"))
    env = ExploreEnv(maps=[occ])
    obs, info = env.reset(seed=3091129604, options={"start_pose": (4.84375, 2.59375, -2.1441778717981785)})
    ends = []
    blacklisted = 0
    term = trunc = False
    while not (term or trunc):
        a = int(np.argmin(obs["points"][: info["n_frontier_points"], 3]))
        obs, _, term, trunc, info = env.step(a)
        ends.append(info["decision_end"])
        blacklisted = max(blacklisted, info["n_blacklisted_cells"])
    assert "stuck" in ends and blacklisted > 0
    assert term and info["explored_ratio"] >= 0.95
    assert info["steps"] < 2000


def test_blacklist_off_keeps_every_frontier(small_env):
    env = small_env(blacklist_failed_goals=False)
    obs, info = env.reset(seed=0)
    assert info["n_blacklisted_cells"] == 0
