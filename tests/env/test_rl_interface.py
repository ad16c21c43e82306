"""What generic RL libraries need from both environments: action masks, the invalid-action modes, numeric
``info`` that vector envs stack, the image observation of LocalExplore-v0 and the small-observation
configuration (no RL library needed here; tests/rl/ trains them)."""

from __future__ import annotations

import csv
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from frontier4d.config import EnvConfig, StateConfig
from frontier4d.env import ExploreEnv, path_at_goal_or_none, small_observation_config
from frontier4d.env.local import IMAGE_LEVELS, LocalEnvConfig, LocalExploreEnv, make_env_from_id
from frontier4d.errors import ActionError, ConfigError
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.maps import OccupancyMap


def _greedy(obs: dict) -> int:
    return int(np.argmin(obs["points"][: int(obs["frontier_mask"].sum()), 3]))


def test_action_masks_are_the_frontier_rows(small_env) -> None:
    env = small_env()
    with pytest.raises(ActionError, match="reset"):
        env.action_masks()
    obs, info = env.reset(seed=0)
    for _ in range(3):
        mask = env.action_masks()
        assert mask.dtype == np.bool_ and mask.shape == (2048,)
        np.testing.assert_array_equal(mask, obs["frontier_mask"].astype(bool))
        np.testing.assert_array_equal(mask, env.action_space.current_mask.astype(bool))
        assert int(mask.sum()) == info["n_frontier_points"] > 0
        obs, *_, info = env.step(_greedy(obs))
    # through Gymnasium's wrappers (the way sb3-contrib's get_action_masks reaches it)
    wrapped = gym.wrappers.TimeLimit(small_env(), max_episode_steps=5)
    wrapped.reset(seed=0)
    assert wrapped.get_wrapper_attr("action_masks")().any()


def test_local_action_masks_allow_every_command(two_rooms: OccupancyMap) -> None:
    env = LocalExploreEnv(maps=[two_rooms])
    env.reset(seed=0)
    assert env.action_masks().tolist() == [True, True, True]


def test_invalid_action_error_is_the_default(small_env) -> None:
    env = small_env()
    obs, info = env.reset(seed=0)
    nf = info["n_frontier_points"]
    with pytest.raises(ActionError, match="not a frontier index"):
        env.step(nf)
    _, _, _, _, info = env.step(0)
    assert info["invalid_action"] is False


def _same_step(env_a: ExploreEnv, env_b: ExploreEnv, a: int, b: int) -> dict:
    """Step ``env_a`` with ``a`` and ``env_b`` with ``b`` from the same reset; both must agree."""
    oa, ra, ta, ua, ia = env_a.step(a)
    ob, rb, tb, ub, ib = env_b.step(b)
    assert (ra, ta, ua) == (rb, tb, ub)
    np.testing.assert_array_equal(oa["points"], ob["points"])
    np.testing.assert_array_equal(ia["start_pose"], ib["start_pose"])
    return ia


def test_invalid_action_nearest_stands_for_a_frontier_row(small_env, two_rooms: OccupancyMap) -> None:
    cfg = EnvConfig(max_points=2048)
    near = ExploreEnv(maps=[two_rooms], config=cfg, invalid_action="nearest")
    ref = small_env()
    obs, info = near.reset(seed=4)
    ref.reset(seed=4)
    nf, n = info["n_frontier_points"], info["n_points"]
    assert n > nf  # there is an obstacle row to pick
    # an obstacle row: the frontier point nearest to it in (x, y)
    xy = obs["points"][:, :2]
    row = nf + (n - nf) // 2
    want = int(np.argmin(((xy[:nf] - xy[row]) ** 2).sum(axis=1)))
    info = _same_step(near, ref, row, want)
    assert info["invalid_action"] is True
    # a padding row: frontier row 0 (nearest to the robot by path distance)
    info = _same_step(near, ref, 2047, 0)
    assert info["invalid_action"] is True
    # a frontier row is taken as it is
    assert _same_step(near, ref, 0, 0)["invalid_action"] is False
    # outside the action space: still an error
    for bad in (-1, 2048):
        with pytest.raises(ActionError, match="outside the action space"):
            near.step(bad)


def test_invalid_action_penalty_keeps_the_robot_still(two_rooms: OccupancyMap) -> None:
    env = ExploreEnv(
        maps=[two_rooms],
        config=EnvConfig(max_points=2048, max_decisions=3),
        invalid_action="penalty",
        invalid_action_penalty=-2.5,
    )
    obs0, info0 = env.reset(seed=0)
    obs, r, term, trunc, info = env.step(2047)
    assert r == -2.5 and not term and not trunc
    assert info["invalid_action"] is True and info["decision_end"] == "invalid_action"
    assert info["decisions"] == 1 and info["steps"] == 0 and info["path_length_m"] == 0.0
    for k in obs0:
        np.testing.assert_array_equal(obs[k], obs0[k])
    obs, r, term, trunc, info = env.step(0)  # a valid decision in between
    assert info["invalid_action"] is False and info["steps"] > 0
    obs, r, term, trunc, info = env.step(int(obs["frontier_mask"].sum()))  # first obstacle row
    assert r == -2.5 and trunc and not term  # the third decision hits max_decisions
    assert info["episode_trace"].decision_points.shape == (3, 2)


def test_invalid_action_options_are_checked(two_rooms: OccupancyMap) -> None:
    with pytest.raises(ConfigError, match="invalid_action must be one of error, nearest, penalty"):
        ExploreEnv(maps=[two_rooms], invalid_action="clip")
    for bad in (math.nan, "1", True):
        with pytest.raises(ConfigError, match="invalid_action_penalty"):
            ExploreEnv(maps=[two_rooms], invalid_action="penalty", invalid_action_penalty=bad)


@pytest.mark.parametrize("mode", ["nearest", "penalty"])
def test_check_env_and_random_actions_in_every_mode(two_rooms: OccupancyMap, mode: str) -> None:
    env = ExploreEnv(
        maps=[two_rooms], config=EnvConfig(max_points=2048, max_decisions=8), invalid_action=mode
    )
    check_env(env, skip_render_check=True)
    rng = np.random.default_rng(0)
    env.reset(seed=1)
    done, n = False, 0
    while not done:  # uniform over the whole action space, as an unmasked learner starts
        _, r, term, trunc, info = env.step(int(rng.integers(2048)))
        done, n = term or trunc, n + 1
    assert n <= 8 and np.isfinite(r)


def test_info_is_numeric_and_stacks(two_rooms: OccupancyMap) -> None:
    env = ExploreEnv(maps=[two_rooms], config=EnvConfig(max_points=2048))
    _, info = env.reset(seed=0)
    assert info["path_at_goal_m"] == math.inf and path_at_goal_or_none(info) is None
    assert info["start_pose"].shape == (3,) and info["start_pose"].dtype == np.float64
    for make in (
        lambda: ExploreEnv(maps=[two_rooms], config=EnvConfig(max_points=2048)),
        lambda: LocalExploreEnv(maps=[two_rooms]),
    ):
        envs = gym.vector.SyncVectorEnv([make, make])
        _, vinfo = envs.reset(seed=[0, 1])
        _, _, _, _, vinfo = envs.step(np.zeros(2, dtype=np.int64))
        strings = {"map_name", "decision_end"}
        for key, value in vinfo.items():
            if key.startswith("_"):
                continue
            assert isinstance(value, np.ndarray), key
            if key in strings:
                assert value.dtype == object and all(isinstance(v, str) for v in value), key
            else:
                assert value.dtype != object, key
        assert vinfo["start_pose"].shape == (2, 3) and vinfo["path_at_goal_m"].dtype == np.float64
        envs.close()


def test_path_at_goal_or_none() -> None:
    assert path_at_goal_or_none({"path_at_goal_m": 3.5}) == 3.5
    for missing in ({}, {"path_at_goal_m": None}, {"path_at_goal_m": math.inf}, {"path_at_goal_m": math.nan}):
        assert path_at_goal_or_none(missing) is None


def test_evaluation_reads_an_unreached_goal_from_inf(tmp_path) -> None:
    # the harness turns the env's inf back into "no success, no path" (an empty path_length_m cell)
    from frontier4d.evaluation import evaluate

    out = evaluate(
        ["generated:1:small"],
        ["greedy"],
        trials=1,
        seed=0,
        out_dir=tmp_path / "eval",
        env_config=EnvConfig(max_decisions=2),
        progress=False,
    )
    (row,) = list(csv.DictReader((out / "episodes.csv").open()))
    assert row["success"] == "0" and row["path_length_m"] == "" and row["termination"] == "truncated"
    assert float(row["total_path_m"]) > 0


def test_local_image_observation(two_rooms: OccupancyMap) -> None:
    codes = LocalExploreEnv(maps=[two_rooms])
    image = make_env_from_id(
        "frontier4d/LocalExplore-v0", EnvConfig(), maps=[two_rooms], local_config={"observation": "image"}
    )
    assert isinstance(image, LocalExploreEnv)
    space = image.observation_space
    assert space.shape == (64, 64, 1) and space.dtype == np.uint8
    assert np.all(space.low == 0) and np.all(space.high == 255)
    check_env(image, skip_render_check=True)
    c0, _ = codes.reset(seed=3)
    i0, _ = image.reset(seed=3)
    for a in (0, 2, 0, 1):
        np.testing.assert_array_equal(i0[:, :, 0], IMAGE_LEVELS[c0])
        assert image.observation_space.contains(i0)
        c0, *_ = codes.step(a)
        i0, *_ = image.step(a)
    assert {int(IMAGE_LEVELS[FREE]), int(IMAGE_LEVELS[OCCUPIED]), int(IMAGE_LEVELS[UNKNOWN])} == {255, 0, 128}
    assert set(np.unique(i0).tolist()) <= {0, 128, 255}
    with pytest.raises(ConfigError, match="observation must be one of codes, image"):
        LocalEnvConfig(observation="rgb").validate()


def test_small_observation_config() -> None:
    cfg = small_observation_config()
    assert cfg.max_points == 1024 and cfg.state.voxel_size_m == 0.5
    assert cfg.sim == EnvConfig().sim and cfg.nav == EnvConfig().nav
    cfg = small_observation_config(256, 0.25, max_decisions=7, state=StateConfig(inflate_obstacles=False))
    assert (cfg.max_points, cfg.state.voxel_size_m, cfg.max_decisions) == (256, 0.25, 7)
    assert cfg.state.inflate_obstacles is False
    with pytest.raises(ConfigError, match="voxel_size_m"):
        small_observation_config(voxel_size_m=0.0)


def _max_points_of_an_episode(spec: str, seed: int) -> int:
    """Largest cloud of a greedy episode on ``spec`` under :func:`small_observation_config`."""
    env = ExploreEnv(maps=[spec], config=small_observation_config())
    obs, info = env.reset(seed=seed)
    most = info["n_points"]
    term = trunc = False
    while not (term or trunc):
        obs, _, term, trunc, info = env.step(_greedy(obs))
        most = max(most, info["n_points"])
    assert term and info["explored_ratio"] >= 0.95
    return most


def test_small_observation_episode_never_hits_the_cap() -> None:
    # a whole greedy episode on a default (16 m) generated map; the full set of 16 is a slow test
    assert _max_points_of_an_episode("generated:3", seed=3) <= 1024


@pytest.mark.slow
@pytest.mark.parametrize("i", range(16))
def test_small_observation_on_every_default_map(i: int) -> None:
    assert _max_points_of_an_episode(f"generated:{i}", seed=i) <= 1024
