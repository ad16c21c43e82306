"""The local-observation environment LocalExplore-v0: crop geometry, rewards, episode ends, contract."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from frontier4d.config import EnvConfig, SimConfig
from frontier4d.env import ENV_IDS, ExploreEnv, register_envs
from frontier4d.env.local import (
    FORWARD,
    LOCAL_ENV_ID,
    ROTATE_LEFT,
    ROTATE_RIGHT,
    LocalEnvConfig,
    LocalExploreEnv,
    crop_offsets,
    local_crop,
    make_env_from_id,
)
from frontier4d.errors import ActionError, ConfigError
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.maps import OccupancyMap

NOISELESS = SimConfig(laser_noise_sigma_m=0.0)


def test_registered_and_check_env(two_rooms: OccupancyMap) -> None:
    assert LOCAL_ENV_ID in register_envs() and LOCAL_ENV_ID in ENV_IDS
    env = gym.make(LOCAL_ENV_ID, maps=[two_rooms])
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (64, 64) and obs.dtype == np.uint8


def test_crop_offsets_exact() -> None:
    fwd, right = crop_offsets(4, 2.0)
    assert fwd[:, 0].tolist() == [0.75, 0.25, -0.25, -0.75]  # row 0 is farthest ahead
    assert right[0].tolist() == [-0.75, -0.25, 0.25, 0.75]  # column grows to the theta+90 side
    assert np.all(fwd == fwd[:, :1]) and np.all(right == right[:1])


def test_crop_is_robot_centred_and_aligned() -> None:
    belief = np.full((40, 40), FREE, dtype=np.uint8)
    belief[20, 25] = OCCUPIED  # 5 cells (+x) from the robot cell (20, 20)
    belief[26, 20] = UNKNOWN  # 6 cells (+y)
    res = 1.0
    off = crop_offsets(16, 1.0)
    # the robot on a cell corner: pixel (i, j) centre = (8 - i - 0.5 ahead, j + 0.5 - 8 right) lands on a
    # cell centre
    pose = (20.0, 20.0, 0.0)  # on the corner: pixel centres land on cell centres
    c = local_crop(belief, pose, res, off)
    assert np.argwhere(c == OCCUPIED).tolist() == [[2, 8]]  # 5.5 m ahead, 0.5 m right: cell (20, 25)
    assert np.argwhere(c == UNKNOWN).tolist() == [[7, 14]]  # 0.5 m ahead, 6.5 m right: cell (26, 20)
    # facing +y: the occupied cell (+x) is now on the robot's left (theta + 90 = pi points to -x)
    c = local_crop(belief, (20.0, 20.0, math.pi / 2), res, off)
    assert np.argwhere(c == OCCUPIED).tolist() == [[7, 2]]  # 0.5 m ahead, -5.5 m right
    assert np.argwhere(c == UNKNOWN).tolist() == [[1, 7]]  # 6.5 m ahead, -0.5 m right
    # outside the grid reads OCCUPIED
    c = local_crop(belief, (1.0, 1.0, 0.0), res, off)
    assert np.all(c[:, :7] == OCCUPIED) and np.all(c[9:, :] == OCCUPIED)


def test_refused_forward_costs_the_collision_penalty_exactly(two_rooms: OccupancyMap) -> None:
    cfg = LocalEnvConfig(sim=NOISELESS, collision_penalty=1.0)
    env = LocalExploreEnv(maps=[two_rooms], config=cfg)
    # (x, y) in metres: 0.2 m from the left wall of room 1 (wall cells end at x = 5/16 m), facing it
    obs, info = env.reset(seed=0, options={"start_pose": (5 / 16 + 0.2, 1.5, math.pi)})
    obs2, r, term, trunc, info = env.step(FORWARD)
    assert info["collided"] and info["collisions"] == 1 and r == -1.0
    assert info["path_length_m"] == 0.0 and info["steps"] == 1 and not (term or trunc)
    assert np.array_equal(obs, obs2)
    # a free forward move is never penalised and pays 1 per m^2 of newly known free space
    env.reset(seed=0, options={"start_pose": (1.0, 1.5, 0.0)})
    before = env.sim.known_free_cells()
    _, r, *_, info = env.step(FORWARD)
    assert not info["collided"] and info["path_length_m"] == pytest.approx(0.3)
    assert r == pytest.approx((env.sim.known_free_cells() - before) / 256.0) and r > 0


def test_rotations_turn_the_view(two_rooms: OccupancyMap) -> None:
    env = LocalExploreEnv(maps=[two_rooms], config=LocalEnvConfig(sim=NOISELESS))
    env.reset(seed=0, options={"start_pose": (1.0, 1.5, 0.0)})
    th0 = env.sim.pose[2]
    env.step(ROTATE_RIGHT)
    assert env.sim.pose[2] == pytest.approx(th0 + math.radians(15))
    env.step(ROTATE_LEFT)
    env.step(ROTATE_LEFT)
    assert env.sim.pose[2] == pytest.approx(th0 - math.radians(15))
    with pytest.raises(ActionError, match="forward"):
        env.step(3)
    with pytest.raises(ActionError):
        env.step("x")


def test_goal_and_step_limit(two_rooms: OccupancyMap, closet: OccupancyMap) -> None:
    env = LocalExploreEnv(maps=[closet], config=LocalEnvConfig(sim=NOISELESS))
    _, info = env.reset(seed=0)
    assert info["explored_ratio"] >= 0.95 and info["path_at_goal_m"] == 0.0
    _, _, term, trunc, info = env.step(ROTATE_LEFT)
    trace = info["episode_trace"]
    assert term and not trunc and trace.explored_curve.shape == (2, 2)
    assert trace.trajectory.shape == (2, 3) and trace.decision_points.shape == (0, 2)
    with pytest.raises(ActionError, match="the episode has ended"):
        env.step(ROTATE_LEFT)  # after the goal: no further step is counted
    env = LocalExploreEnv(maps=[two_rooms], config=LocalEnvConfig(sim=NOISELESS, max_steps=3))
    _, info = env.reset(seed=0, options={"start_pose": (1.0, 1.5, 0.0)})
    assert info["path_at_goal_m"] == math.inf  # not reached (path_at_goal_or_none: None)
    ends = [env.step(ROTATE_LEFT)[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (False, True)]
    assert env.max_steps == 3
    with pytest.raises(ActionError, match="the episode has ended"):
        env.step(ROTATE_LEFT)  # after truncation too


def test_same_seed_same_rollout(two_rooms: OccupancyMap) -> None:
    def rollout(seed: int) -> list:
        env = LocalExploreEnv(maps=[two_rooms])
        obs, _ = env.reset(seed=seed)
        out = [obs.copy()]
        for a in [0, 0, 2, 0, 1, 0, 0]:
            obs, r, *_ = env.step(a)
            out.append((obs.copy(), r))
        return out

    a, b = rollout(5), rollout(5)
    assert np.array_equal(a[0], b[0])
    assert all(np.array_equal(x[0], y[0]) and x[1] == y[1] for x, y in zip(a[1:], b[1:], strict=True))


def test_make_env_from_id_and_config_errors() -> None:
    ec = EnvConfig(sim=NOISELESS, explored_ratio_goal=0.9)
    env = make_env_from_id(LOCAL_ENV_ID, ec, local_config={"max_steps": 7})
    assert isinstance(env, LocalExploreEnv) and env.max_steps == 7
    assert env.config.sim == NOISELESS and env.config.explored_ratio_goal == 0.9
    assert isinstance(make_env_from_id("frontier4d/Explore-v0", ec), ExploreEnv)
    with pytest.raises(ConfigError, match="unknown environment id"):
        make_env_from_id("frontier4d/Nope-v0", ec)
    with pytest.raises(ConfigError, match="unknown LocalEnvConfig"):
        make_env_from_id(LOCAL_ENV_ID, ec, local_config={"crop": 3})
    with pytest.raises(ConfigError, match="crop"):
        LocalExploreEnv(config=LocalEnvConfig(crop_size_m=0.05))
    with pytest.raises(ConfigError, match="max_steps"):
        LocalEnvConfig(max_steps=0).validate()
