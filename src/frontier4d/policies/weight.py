"""The learned ``weight`` method (after Niroui et al. 2019; paper Sec. V-B): a network picks w of Eq. 6.

At every decision the network :class:`frontier4d.nets.weightnet.WeightQNet` reads the 4-D cloud and
gives a Q-value to each candidate weight ``w`` in ``WeightNetConfig.weights`` (default 0, 0.1, ..., 1);
the cost method (:class:`frontier4d.policies.classic.CostPolicy`: k-means frontier centres, information
gain by ray casting, ``cost = w d + (1 - w)(1 - g)``) then picks the frontier with that ``w``.

Training (``frontier4d train --algo weight``) is the double DQN of :mod:`frontier4d.learning.dqn` with
:class:`WeightLearner`: the action is the index of ``w``, the environment is
:class:`WeightActionEnv` (``ExploreEnv`` whose action is a weight index), and reward, discount, replay,
target network and checkpoints are exactly the dgcnn learner's. Warm-up teacher
(``prefill_teacher_prob``): the paper's cost method, ``w = 0.5``.

Weights: ``frontier4d/weights/weight.safetensors`` + ``weight.json`` (format ``frontier4d-weight-v1``);
none are shipped until a real training run has produced them, and ``make_policy("weight")`` then raises
a :class:`~frontier4d.errors.CheckpointError` that says how to train and pass ``checkpoint=``.

The weight-file helpers (:func:`save_net_weights`, :func:`load_net_weights`, :func:`resolve_weights`) are
:mod:`frontier4d.learning.dqn`'s, shared by every learner and re-exported here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from frontier4d.errors import ActionError, ConfigError
from frontier4d.nets.weightnet import WeightNetConfig, WeightQNet
from frontier4d.nets.weights import (
    WEIGHTS_DIR,
    load_net_weights,
    resolve_device,
    resolve_weights,
)
from frontier4d.policies.classic import CostPolicy, choose_by_cost
from frontier4d.policies.registry import register_policy

WEIGHT_FORMAT = "frontier4d-weight-v1"
SHIPPED_WEIGHTS = WEIGHTS_DIR / "weight.safetensors"


# ------------------------------------------------------------------ weight -> frontier
def frontier_for_weight(cost: CostPolicy, obs: dict, weight: float) -> int:
    """The observation row the cost method (Eq. 6) picks with weight ``weight`` (cost must be reset)."""
    idx, d, g = cost.candidates(obs)
    best, _ = choose_by_cost(d, g, float(weight))
    return int(idx[best])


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
