"""The HouseExpo baseline ``cnn`` (Li et al. 2019; the paper's "baseline", Sec. V-B).

A CNN (:class:`frontier4d.nets.cnnnet.LocalCNN`) maps the robot-centred local crop of the belief map
(:class:`frontier4d.env.local.LocalExploreEnv`, ``frontier4d/LocalExplore-v0``) straight to a movement
command (forward, rotate left, rotate right). There is no frontier, planner or path follower: when the
crop holds no unknown space the policy can only wander, which is the failure the paper describes.

**Training** (``frontier4d train --algo cnn``): the shared double DQN of :mod:`frontier4d.learning.dqn`
(:class:`CNNLearner`, same loop, n-step option, target network, Huber loss, Adam, resumable
checkpoints) on LocalExplore-v0 over the same training maps as dgcnn. One environment step is one
command, so the schedule is longer than the frontier learners' (:func:`cnn_dqn_config`). Replay states
are crops packed four 2-bit codes per byte (1 KiB per 64 x 64 crop). Warm-up teacher: a wall-avoiding
wanderer (forward when the 0.3 m strip ahead is known free, else rotate right).

**Evaluation.** The policy declares ``env_id = "frontier4d/LocalExplore-v0"``; the harness
(:mod:`frontier4d.evaluation.harness`) builds that env for it (same simulator settings, start poses, noise
seeds and 95% goal as every other policy) and steps it command by command; the path length is recorded
only for episodes that reach 95%. Acting is epsilon-greedy with ``epsilon = 0.05`` by default (seeded by
the harness's policy seed), the usual DQN evaluation setting: a purely greedy command policy can lock
into a left-right oscillation that never ends.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from frontier4d.errors import ActionError, ConfigError
from frontier4d.nets.cnnnet import CNNConfig, LocalCNN
from frontier4d.nets.weights import (
    WEIGHTS_DIR,
    load_net_weights,
    resolve_device,
    resolve_weights,
)
from frontier4d.policies.registry import register_policy

CNN_FORMAT = "frontier4d-cnn-v1"
SHIPPED_WEIGHTS = WEIGHTS_DIR / "cnn.safetensors"
LOCAL_ENV_ID = "frontier4d/LocalExplore-v0"


# ------------------------------------------------------------------ policy
class CNNPolicy:
    """Epsilon-greedy commands of a trained :class:`LocalCNN` on LocalExplore-v0 observations.

    Args:
        checkpoint: weights file / run folder / checkpoint folder (None = the shipped weights).
        device: ``cpu``, ``cuda`` or ``auto``.
        epsilon: probability of a uniformly random command (0 = purely greedy).
        seed: seed of the random commands (``reset(env, seed)`` overrides it per episode).
    """

    name = "cnn"
    env_id = LOCAL_ENV_ID
    """The environment this policy acts in (the evaluation harness builds it from the run's config)."""

    def __init__(
        self,
        checkpoint: str | Path | None = None,
        device: str = "cpu",
        epsilon: float = 0.05,
        seed: int | None = None,
    ) -> None:
        if not 0.0 <= float(epsilon) <= 1.0:
            raise ConfigError(f"cnn: epsilon must be in [0, 1], got {epsilon}")
        self.epsilon = float(epsilon)
        self.device = resolve_device(device)
        self.checkpoint = resolve_weights(checkpoint, SHIPPED_WEIGHTS, "cnn.safetensors", "cnn")
        self.net = load_net_weights(self.checkpoint, CNN_FORMAT, LocalCNN, CNNConfig, self.device)
        self.config: CNNConfig = self.net.config
        self._seed = seed
        self._rng = np.random.default_rng(seed)

    def reset(self, env: Any = None, seed: int | None = None) -> None:
        if seed is not None:
            self._seed = seed
        self._rng = np.random.default_rng(self._seed)

    @torch.no_grad()
    def q_values(self, obs: Any) -> np.ndarray:
        crop = np.asarray(obs) if not isinstance(obs, dict) else None
        s = self.config.crop_px
        if crop is None or crop.shape != (s, s):
            got = "a frontier observation (dict)" if isinstance(obs, dict) else f"shape {np.shape(obs)}"
            raise ActionError(f"cnn acts on {LOCAL_ENV_ID} crops of {s} x {s}, got {got}")
        return self.net(torch.from_numpy(crop.astype(np.uint8)[None]).to(self.device))[0].cpu().numpy()

    def act(self, obs: Any) -> int:
        q = self.q_values(obs)
        if self.epsilon > 0 and self._rng.random() < self.epsilon:
            return int(self._rng.integers(len(q)))
        return int(np.argmax(q))


@register_policy("cnn")
def make_cnn(
    checkpoint: str | None = None, device: str = "cpu", epsilon: float = 0.05, seed: int | None = None
) -> CNNPolicy:
    return CNNPolicy(checkpoint=checkpoint, device=device, epsilon=epsilon, seed=seed)
