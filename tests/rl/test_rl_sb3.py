"""Stable-Baselines3 and sb3-contrib on both environments, out of the box: their ``check_env`` in every
observation mode, MaskablePPO on Explore-v0 (masks found through wrappers and vector envs), plain PPO on
the unmasked options, and CnnPolicy on LocalExplore-v0's image observation. A few hundred steps each, one
torch thread, small generated maps (skipped without the ``rl`` extra)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytestmark = pytest.mark.rl

sb3 = pytest.importorskip("stable_baselines3", reason="needs the rl extra: pip install 'frontier4d[rl]'")
sb3_contrib = pytest.importorskip("sb3_contrib", reason="needs the rl extra: pip install 'frontier4d[rl]'")
torch = pytest.importorskip("torch")

from sb3_contrib import MaskablePPO  # noqa: E402
from sb3_contrib.common.maskable.utils import get_action_masks, is_masking_supported  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.env_checker import check_env as sb3_check_env  # noqa: E402
from stable_baselines3.common.preprocessing import is_image_space  # noqa: E402
from stable_baselines3.common.torch_layers import NatureCNN  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

from frontier4d.env import ExploreEnv, small_observation_config  # noqa: E402
from frontier4d.env.local import LocalEnvConfig, LocalExploreEnv  # noqa: E402

SMALL_MAPS = [f"generated:{i}:small" for i in range(4)]


def _explore(**kw) -> gym.Env:
    return gym.make("frontier4d/Explore-v0", maps=SMALL_MAPS, config=small_observation_config(), **kw)


def _params(model) -> np.ndarray:
    return torch.nn.utils.parameters_to_vector(model.policy.parameters()).detach().numpy().copy()


@pytest.mark.parametrize("invalid_action", ["error", "nearest", "penalty"])
def test_sb3_check_env_explore(invalid_action: str) -> None:
    env = ExploreEnv(maps=SMALL_MAPS, config=small_observation_config(), invalid_action=invalid_action)
    sb3_check_env(env, warn=False)


@pytest.mark.parametrize("observation", ["codes", "image"])
def test_sb3_check_env_local(observation: str) -> None:
    sb3_check_env(
        LocalExploreEnv(maps=SMALL_MAPS, config=LocalEnvConfig(observation=observation)), warn=False
    )


def test_masks_are_found_through_wrappers_and_vector_envs() -> None:
    env = _explore()
    assert is_masking_supported(env)
    env.reset(seed=0)
    np.testing.assert_array_equal(get_action_masks(env), env.unwrapped.action_masks())
    venv = DummyVecEnv([_explore, _explore])
    assert is_masking_supported(venv)
    venv.seed(3)
    obs = venv.reset()
    masks = get_action_masks(venv)
    assert masks.shape == (2, 1024) and masks.dtype == np.bool_
    np.testing.assert_array_equal(masks, obs["frontier_mask"].astype(bool))
    local = DummyVecEnv([lambda: gym.make("frontier4d/LocalExplore-v0", maps=SMALL_MAPS)])
    assert is_masking_supported(local) and get_action_masks(local).tolist() == [[True, True, True]]


def test_maskable_ppo_trains_on_explore() -> None:
    env = _explore()
    model = MaskablePPO("MultiInputPolicy", env, n_steps=128, batch_size=64, n_epochs=2, seed=0)
    before = _params(model)
    model.learn(total_timesteps=256)  # the paper protocol's default action mode: any invalid action raises
    assert model.num_timesteps >= 256
    assert not np.array_equal(before, _params(model))
    obs, _ = env.reset(seed=5)
    for _ in range(5):
        mask = get_action_masks(env)
        action, _ = model.predict(obs, action_masks=mask, deterministic=True)
        assert mask[int(action)]
        obs, *_, info = env.step(action)
        assert info["invalid_action"] is False


def test_maskable_ppo_same_seed_same_weights() -> None:
    def train() -> np.ndarray:
        model = MaskablePPO("MultiInputPolicy", _explore(), n_steps=64, batch_size=32, n_epochs=1, seed=7)
        model.learn(total_timesteps=64)
        return _params(model)

    np.testing.assert_array_equal(train(), train())


@pytest.mark.parametrize("invalid_action", ["nearest", "penalty"])
def test_plain_ppo_runs_unmasked(invalid_action: str) -> None:
    env = _explore(invalid_action=invalid_action)
    model = PPO("MultiInputPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0)
    before = _params(model)
    model.learn(total_timesteps=128)
    assert not np.array_equal(before, _params(model))
    obs, _ = env.reset(seed=1)
    invalid = 0
    for _ in range(10):
        action, _ = model.predict(obs)
        obs, reward, term, trunc, info = env.step(action)
        invalid += info["invalid_action"]
        if invalid_action == "penalty" and info["invalid_action"]:
            assert reward == -1.0
        if term or trunc:
            obs, _ = env.reset()
    assert invalid > 0  # an unmasked policy over 1,024 rows picks non-frontier rows, and runs on


def test_cnn_policy_on_local_image() -> None:
    env = gym.make("frontier4d/LocalExplore-v0", maps=SMALL_MAPS, config=LocalEnvConfig(observation="image"))
    assert is_image_space(env.observation_space)
    model = PPO("CnnPolicy", env, n_steps=32, batch_size=32, n_epochs=1, seed=0)
    assert isinstance(model.policy.features_extractor, NatureCNN)
    before = _params(model)
    model.learn(total_timesteps=64)
    assert not np.array_equal(before, _params(model))
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs)
    assert env.action_space.contains(int(action))
