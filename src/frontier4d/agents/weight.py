"""The learned ``weight`` method (after Niroui et al. 2019; paper Sec. V-B): a network picks w of Eq. 6.

At every decision the network :class:`frontier4d.nets.weightnet.WeightQNet` reads the 4-D cloud and
gives a Q-value to each candidate weight ``w`` in ``WeightNetConfig.weights`` (default 0, 0.1, ..., 1);
the cost method (:class:`frontier4d.agents.classic.CostPolicy`: k-means frontier centres, information
gain by ray casting, ``cost = w d + (1 - w)(1 - g)``) then picks the frontier with that ``w``.

Training (``frontier4d train --algo weight``) is the double DQN of :mod:`frontier4d.agents.dqn` with
:class:`WeightLearner`: the action is the index of ``w``, the environment is
:class:`WeightActionEnv` (``ExploreEnv`` whose action is a weight index), and reward, discount, replay,
target network and checkpoints are exactly the dgcnn learner's. Warm-up teacher
(``prefill_teacher_prob``): the paper's cost method, ``w = 0.5``.

Weights: ``frontier4d/weights/weight.safetensors`` + ``weight.json`` (format ``frontier4d-weight-v1``);
none are shipped until a real training run has produced them, and ``make_policy("weight")`` then raises
a :class:`~frontier4d.errors.CheckpointError` that says how to train and pass ``checkpoint=``.

The weight-file helpers (:func:`save_net_weights`, :func:`load_net_weights`, :func:`resolve_weights`) are
:mod:`frontier4d.agents.dqn`'s, shared by every learner and re-exported here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from frontier4d.agents.base import register_policy
from frontier4d.agents.classic import CostPolicy, choose_by_cost
from frontier4d.agents.dqn import (
    WEIGHTS_DIR,
    DQNConfig,
    DQNLearner,
    load_net_weights,
    resolve_device,
    resolve_weights,
    save_net_weights,
)
from frontier4d.agents.replay import StateReplay, StateSample
from frontier4d.errors import ActionError, ConfigError
from frontier4d.nets import CompactCloud
from frontier4d.nets.weightnet import WEIGHT_NET_CONFIGS, WeightNetConfig, WeightQNet

WEIGHT_FORMAT = "frontier4d-weight-v1"
SHIPPED_WEIGHTS = WEIGHTS_DIR / "weight.safetensors"


# ------------------------------------------------------------------ weight -> frontier
def frontier_for_weight(cost: CostPolicy, obs: dict, weight: float) -> int:
    """The observation row the cost method (Eq. 6) picks with weight ``weight`` (cost must be reset)."""
    idx, d, g = cost.candidates(obs)
    best, _ = choose_by_cost(d, g, float(weight))
    return int(idx[best])


class WeightActionEnv(gym.Wrapper):
    """``ExploreEnv`` whose action is an index into ``weights``: the cost method with that ``w`` chooses
    the frontier, then the wrapped env executes it. Observation, reward and episode ends are the wrapped
    env's. The cost method's k-means seed is drawn from the wrapped env's ``np_random`` at every reset."""

    def __init__(self, env: gym.Env, weights: tuple[float, ...]) -> None:
        super().__init__(env)
        self.weights = tuple(float(w) for w in weights)
        self.action_space = spaces.Discrete(len(self.weights))
        self._cost = CostPolicy()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._cost.reset(self.env, seed=int(self.env.unwrapped.np_random.integers(2**31 - 1)))
        self._obs = obs
        return obs, info

    def step(self, action):
        k = int(action)
        if not 0 <= k < len(self.weights):
            raise ActionError(f"weight index {action!r} outside 0..{len(self.weights) - 1}")
        if getattr(self, "_obs", None) is None:
            raise ActionError("call reset() before step()")
        row = frontier_for_weight(self._cost, self._obs, self.weights[k])
        obs, reward, terminated, truncated, info = self.env.step(row)
        self._obs = obs
        info["weight"] = self.weights[k]
        return obs, reward, terminated, truncated, info


# ------------------------------------------------------------------ learner
class _WeightReplay(StateReplay):
    """The state replay (each cloud stored once, with its spatial kNN graph) whose action is a weight
    index, not a frontier row (the learner's ``store`` checks it against the weight set)."""

    check_actions = False


class WeightLearner(DQNLearner):
    """Double DQN over the weight set (the dgcnn loop, TD loss and checkpoints; a :class:`WeightQNet`)."""

    algo = "weight"
    weights_file = "weight.safetensors"

    def build_net(self, net_config: WeightNetConfig) -> WeightQNet:
        return WeightQNet(net_config)

    def build_buffer(self) -> _WeightReplay:
        return _WeightReplay(
            self.config.buffer_size,
            self.config.replay_dtype,
            store_graphs=self.config.replay_graphs,
            share_window=4 * self.config.n_step + 4,
        )

    @classmethod
    def net_config_from_dict(cls, data: dict) -> WeightNetConfig:
        return WeightNetConfig.from_dict(data)

    def n_actions(self, state: CompactCloud) -> int:
        return len(self.net_config.weights) if state.n_frontier > 0 else 0

    def env_action(self, state: CompactCloud, action: int) -> int:
        return int(action)

    def teacher(self, state: CompactCloud) -> int:
        """The cost method's fixed ``w = 0.5`` (the nearest weight in the set)."""
        return int(np.argmin(np.abs(np.asarray(self.net_config.weights) - 0.5)))

    def store(self, state, action, ret, next_state, terminated, discount, demo: bool = False) -> None:
        if demo:
            raise ConfigError("the weight learner has no demonstration buffer (pretrain_demos must be 0)")
        if not 0 <= action < len(self.net_config.weights):
            raise ConfigError(f"replay: weight index {action} outside the weight set")
        super().store(state, action, ret, next_state, terminated, discount)

    @torch.no_grad()
    def q_values(self, cloud: CompactCloud) -> np.ndarray:
        return self.q.forward_packed(self.q.pack([cloud], self.device))[0].cpu().numpy()

    def td_loss(self, batch: StateSample) -> tuple[torch.Tensor, torch.Tensor]:
        """Double-DQN loss (Eq. 7-8) over the weight set on packed clouds with their stored graphs: one
        packing of the next states shared by the online (selects) and target (evaluates) passes."""
        dev, q = self.device, self.q
        q_all = q.forward_packed(q.pack(batch.obs, dev))
        with torch.no_grad():
            nxt = q.pack(batch.next_obs, dev)
            online, target = q.forward_packed(nxt), self.target.forward_packed(nxt)
            has_next = torch.from_numpy((nxt.n_frontier > 0) & ~batch.terminated).to(dev)
        self.last_margin_loss = None
        return self.double_dqn_loss(q_all, batch, online, target, has_next)

    def save_weights(self, path: str | Path) -> None:
        save_net_weights(self.q, path, WEIGHT_FORMAT)

    def load_weights(self, path: str | Path) -> WeightQNet:
        return load_net_weights(path, WEIGHT_FORMAT, WeightQNet, WeightNetConfig, self.device)


def training_setup(setup: str, maps: list) -> tuple[type[DQNLearner], WeightNetConfig, DQNConfig, Any]:
    """(learner class, net config, DQN config, env factory) of ``frontier4d train --algo weight``.

    ``setup``: ``default`` (narrow net on 0.25 m voxels, batched updates, half-teacher warm-up) or
    ``paper`` (paper-width net, 32 batch-1 updates per step, random warm-up); both Table 1 otherwise.
    """
    from frontier4d.config import EnvConfig
    from frontier4d.env import ExploreEnv

    if setup not in WEIGHT_NET_CONFIGS:
        raise ConfigError(f"unknown training setup {setup!r}; available: {', '.join(WEIGHT_NET_CONFIGS)}")
    net = WEIGHT_NET_CONFIGS[setup]
    dqn = DQNConfig(paper_updates=True, prefill_teacher_prob=0.0) if setup == "paper" else DQNConfig()
    maps = list(maps)

    def factory() -> WeightActionEnv:
        return WeightActionEnv(ExploreEnv(maps=maps, config=EnvConfig()), net.weights)

    return WeightLearner, net, dqn, factory


# ------------------------------------------------------------------ policy
class WeightPolicy:
    """The weight method: ``w* = argmax_w Q(X_t, w)``, then the cost method (Eq. 6) with ``w*``.

    Args:
        checkpoint: weights file / run folder / checkpoint folder (None = the shipped weights).
        device: ``cpu``, ``cuda`` or ``auto``.
        seed: k-means seed of the cost method (``reset(env, seed)`` overrides it per episode).
    """

    name = "weight"

    def __init__(
        self, checkpoint: str | Path | None = None, device: str = "cpu", seed: int | None = None
    ) -> None:
        self.device = resolve_device(device)
        self.checkpoint = resolve_weights(checkpoint, SHIPPED_WEIGHTS, "weight.safetensors", "weight")
        self.net = load_net_weights(self.checkpoint, WEIGHT_FORMAT, WeightQNet, WeightNetConfig, self.device)
        self.config: WeightNetConfig = self.net.config
        self._cost = CostPolicy(seed=seed)
        self.last_weight: float | None = None

    def reset(self, env: Any = None, seed: int | None = None) -> None:
        """Bind the cost method to ``env`` (it reads the belief map) and reseed its k-means."""
        self._cost.reset(env, seed=seed)
        self.last_weight = None

    @torch.no_grad()
    def q_values(self, obs: dict) -> np.ndarray:
        """Q-value of every candidate weight (``config.weights`` order)."""
        cloud = self.net.cloud_from_obs(obs)
        if cloud.n_frontier == 0:
            raise ActionError("weight: the observation has no frontier point to choose")
        return self.net.forward_packed(self.net.pack([cloud], self.device))[0].cpu().numpy()

    def act(self, obs: dict) -> int:
        if self._cost._env is None:
            raise ConfigError(
                "the weight policy needs reset(env) before act(): its cost method reads the belief map"
            )
        w = float(self.config.weights[int(np.argmax(self.q_values(obs)))])
        self.last_weight = w
        return frontier_for_weight(self._cost, obs, w)


@register_policy("weight")
def make_weight(checkpoint: str | None = None, device: str = "cpu", seed: int | None = None) -> WeightPolicy:
    return WeightPolicy(checkpoint=checkpoint, device=device, seed=seed)


__all__ = [
    "SHIPPED_WEIGHTS",
    "WEIGHT_FORMAT",
    "WeightActionEnv",
    "WeightLearner",
    "WeightPolicy",
    "frontier_for_weight",
    "load_net_weights",
    "resolve_weights",
    "save_net_weights",
    "training_setup",
]
