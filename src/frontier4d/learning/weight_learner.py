"""The ``weight`` baseline's learner: double DQN over the cost weights ``w`` (:class:`WeightLearner`)
in :class:`WeightActionEnv` (``ExploreEnv`` whose action is a weight index), with the loop of
:func:`frontier4d.learning.training.train`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from frontier4d.config import EnvConfig
from frontier4d.env import ExploreEnv
from frontier4d.errors import ActionError, ConfigError
from frontier4d.learning.dqn import DQNConfig, DQNLearner
from frontier4d.learning.replay import StateReplay, StateSample
from frontier4d.nets import CompactCloud
from frontier4d.nets.weightnet import WEIGHT_NET_CONFIGS, WeightNetConfig, WeightQNet
from frontier4d.nets.weights import (
    load_net_weights,
    save_net_weights,
)
from frontier4d.policies.classic import CostPolicy
from frontier4d.policies.weight import WEIGHT_FORMAT, frontier_for_weight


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

    if setup not in WEIGHT_NET_CONFIGS:
        raise ConfigError(f"unknown training setup {setup!r}; available: {', '.join(WEIGHT_NET_CONFIGS)}")
    net = WEIGHT_NET_CONFIGS[setup]
    dqn = DQNConfig(paper_updates=True, prefill_teacher_prob=0.0) if setup == "paper" else DQNConfig()
    maps = list(maps)

    def factory() -> WeightActionEnv:
        return WeightActionEnv(ExploreEnv(maps=maps, config=EnvConfig()), net.weights)

    return WeightLearner, net, dqn, factory
