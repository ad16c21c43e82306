"""The HouseExpo baseline ``cnn`` (Li et al. 2019; the paper's "baseline", Sec. V-B).

A CNN (:class:`frontier4d.nets.cnn.LocalCNN`) maps the robot-centred local crop of the belief map
(:class:`frontier4d.env.local.LocalExploreEnv`, ``frontier4d/LocalExplore-v0``) straight to a movement
command (forward, rotate left, rotate right). There is no frontier, planner or path follower: when the
crop holds no unknown space the policy can only wander, which is the failure the paper describes.

**Training** (``frontier4d train --algo cnn``): the shared double DQN of :mod:`frontier4d.agents.dqn`
(:class:`CNNLearner`, same loop, n-step option, target network, Huber loss, Adam, resumable
checkpoints) on LocalExplore-v0 over the same training maps as dgcnn. One environment step is one
command, so the schedule is longer than the frontier learners' (:func:`cnn_dqn_config`). Replay states
are crops packed four 2-bit codes per byte (1 KiB per 64 x 64 crop). Warm-up teacher: a wall-avoiding
wanderer (forward when the 0.3 m strip ahead is known free, else rotate right).

**Evaluation.** The policy declares ``env_id = "frontier4d/LocalExplore-v0"``; the harness
(:mod:`frontier4d.eval.harness`) builds that env for it (same simulator settings, start poses, noise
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

from frontier4d.agents.base import register_policy
from frontier4d.agents.dqn import (
    WEIGHTS_DIR,
    DQNConfig,
    DQNLearner,
    load_net_weights,
    resolve_device,
    resolve_weights,
    save_net_weights,
)
from frontier4d.agents.replay import Sample, TransitionRing
from frontier4d.errors import ActionError, ConfigError
from frontier4d.grid import FREE
from frontier4d.nets.cnn import CNNConfig, LocalCNN

CNN_FORMAT = "frontier4d-cnn-v1"
SHIPPED_WEIGHTS = WEIGHTS_DIR / "cnn.safetensors"
LOCAL_ENV_ID = "frontier4d/LocalExplore-v0"


# ------------------------------------------------------------------ replay of packed crops
def pack_codes(crop: np.ndarray) -> np.ndarray:
    """``uint8 [S, S]`` codes 0..3 -> ``uint8 [ceil(S*S / 4)]`` (four 2-bit codes per byte)."""
    flat = np.ascontiguousarray(crop, dtype=np.uint8).reshape(-1)
    pad = (-flat.size) % 4
    if pad:
        flat = np.concatenate([flat, np.zeros(pad, np.uint8)])
    q = flat.reshape(-1, 4)
    return (q[:, 0] | (q[:, 1] << 2) | (q[:, 2] << 4) | (q[:, 3] << 6)).astype(np.uint8)


def unpack_codes(packed: np.ndarray, side: int) -> np.ndarray:
    """Inverse of :func:`pack_codes` on ``[..., n_bytes]`` -> ``uint8 [..., side, side]``."""
    shifts = np.array([0, 2, 4, 6], dtype=np.uint8)
    codes = (packed[..., :, None] >> shifts) & 3
    codes = codes.reshape(*packed.shape[:-1], -1)[..., : side * side]
    return codes.reshape(*packed.shape[:-1], side, side).astype(np.uint8)


class CropReplayBuffer(TransitionRing):
    """Ring buffer of ``(crop, command, return, next crop, terminated, discount)`` (packed crops)."""

    label = "crop replay"

    def __init__(self, capacity: int, side: int) -> None:
        if capacity < 1 or side < 1:
            raise ConfigError(f"crop replay: capacity and side must be >= 1, got {capacity}, {side}")
        super().__init__(capacity)
        self.side = int(side)
        nb = (self.side * self.side + 3) // 4
        self._obs = np.zeros((self.capacity, nb), np.uint8)
        self._next = np.zeros((self.capacity, nb), np.uint8)

    def add(
        self,
        crop: np.ndarray,
        action: int,
        reward: float,
        next_crop: np.ndarray,
        terminated: bool,
        discount: float,
    ) -> None:
        if crop.shape != (self.side, self.side) or next_crop.shape != (self.side, self.side):
            raise ConfigError(f"crop replay: crops must be {self.side} x {self.side}, got {crop.shape}")
        i = self.pos
        self._obs[i], self._next[i] = pack_codes(crop), pack_codes(next_crop)
        self._push(action, reward, terminated, discount)

    def sample(self, batch_size: int, rng: np.random.Generator) -> Sample:
        idx = self._draw(batch_size, rng)
        return Sample(
            obs=unpack_codes(self._obs[idx], self.side),
            next_obs=unpack_codes(self._next[idx], self.side),
            **self._columns(idx),
        )

    def mean_points(self) -> float:
        """Pixels per stored crop (the training log's "mean_points" column)."""
        return float(self.side * self.side) if self.size else 0.0

    def save(self, path: str | Path) -> None:
        n = self.size
        np.savez(
            path,
            capacity=np.int64(self.capacity),
            side=np.int64(self.side),
            obs=self._obs[:n],
            next=self._next[:n],
            **self._ring_arrays(),
        )

    @classmethod
    def _from_npz(cls, z) -> CropReplayBuffer:
        buf = cls(int(z["capacity"]), int(z["side"]))
        n = int(z["size"])
        buf._obs[:n], buf._next[:n] = z["obs"], z["next"]
        return buf


# ------------------------------------------------------------------ learner
def wander_teacher(
    crop: np.ndarray, px_per_m: float = 16.0, step_m: float = 0.3, half_width_m: float = 0.2
) -> int:
    """Forward (0) when the strip ``step_m`` ahead of the robot, ``2 * half_width_m`` wide, is known
    FREE in the crop, else rotate right (2)."""
    s = crop.shape[0]
    c = s / 2.0
    rows = slice(max(int(np.floor(c - (step_m + 0.15) * px_per_m)), 0), int(c))
    half = half_width_m * px_per_m
    cols = slice(max(int(np.floor(c - half)), 0), int(np.ceil(c + half)))
    return 0 if np.all(crop[rows, cols] == FREE) else 2


class CNNLearner(DQNLearner):
    """Double DQN over the three commands with :class:`LocalCNN` (the shared loop and checkpoints)."""

    algo = "cnn"
    weights_file = "cnn.safetensors"

    def build_net(self, net_config: CNNConfig) -> LocalCNN:
        return LocalCNN(net_config)

    def build_buffer(self) -> CropReplayBuffer:
        return CropReplayBuffer(self.config.buffer_size, self.net_config.crop_px)

    @classmethod
    def net_config_from_dict(cls, data: dict) -> CNNConfig:
        return CNNConfig.from_dict(data)

    def encode(self, obs: Any, env: Any = None) -> np.ndarray:
        crop = np.asarray(obs, dtype=np.uint8)
        s = self.net_config.crop_px
        if crop.shape != (s, s):
            raise ConfigError(f"cnn: observation of shape {crop.shape}, the net expects {s} x {s} crops")
        return crop.copy()

    def n_actions(self, state: np.ndarray) -> int:
        return int(self.net_config.n_actions)

    def env_action(self, state: np.ndarray, action: int) -> int:
        return int(action)

    def teacher(self, state: np.ndarray) -> int:
        return wander_teacher(state)

    def store(self, state, action, ret, next_state, terminated, discount, demo: bool = False) -> None:
        if demo:
            raise ConfigError("the cnn learner has no demonstration buffer (pretrain_demos must be 0)")
        self.buffer.add(state, action, ret, next_state, terminated, discount)

    @torch.no_grad()
    def q_values(self, state: np.ndarray) -> np.ndarray:
        return self.q(torch.from_numpy(state[None]).to(self.device))[0].cpu().numpy()

    def td_loss(self, batch: Sample) -> tuple[torch.Tensor, torch.Tensor]:
        """Double DQN (Eq. 8) on crops: the online net picks the next command, the target net values it;
        no bootstrap after a terminal transition (95% explored)."""
        dev = self.device
        q_all = self.q(torch.from_numpy(batch.obs).to(dev))
        with torch.no_grad():
            nxt = torch.from_numpy(batch.next_obs).to(dev)
            online, target = self.q(nxt), self.target(nxt)
        return self.double_dqn_loss(q_all, batch, online, target, ~torch.from_numpy(batch.terminated).to(dev))

    def save_weights(self, path: str | Path) -> None:
        save_net_weights(self.q, path, CNN_FORMAT)

    def load_weights(self, path: str | Path) -> LocalCNN:
        return load_net_weights(path, CNN_FORMAT, LocalCNN, CNNConfig, self.device)


def cnn_dqn_config() -> DQNConfig:
    """Double-DQN settings of the cnn baseline, in *commands* (one env step = one command).

    Table 1 values where they carry over (gamma 0.99, lr 1e-3, buffer 50,000, target update 4,000
    steps); the schedule is scaled to command steps (a 95% episode is ~500-1,500 commands where a frontier
    episode is ~150-250 decisions): 500,000 steps, epsilon annealed over 100,000, learning from 5,000.
    """
    return DQNConfig(
        total_steps=500_000,
        exploration_steps=100_000,
        learning_starts=5_000,
        target_update_steps=4_000,
        log_every=1_000,
        checkpoint_every=25_000,
        prefill_teacher_prob=0.5,
    )


def training_setup(setup: str, maps: list) -> tuple[type[DQNLearner], CNNConfig, DQNConfig, Any]:
    """(learner class, net config, DQN config, env factory) of ``frontier4d train --algo cnn``
    (``setup`` ``default`` or ``paper``: the same network and schedule; the paper gives no settings)."""
    from frontier4d.env.local import LocalEnvConfig, LocalExploreEnv

    if setup not in ("default", "paper"):
        raise ConfigError(f"unknown training setup {setup!r}; available: default, paper")
    env_cfg = LocalEnvConfig()
    net = CNNConfig(crop_px=env_cfg.crop_px)
    maps = list(maps)

    def factory() -> LocalExploreEnv:
        return LocalExploreEnv(maps=maps, config=env_cfg)

    return CNNLearner, net, cnn_dqn_config(), factory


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


__all__ = [
    "CNN_FORMAT",
    "SHIPPED_WEIGHTS",
    "CNNLearner",
    "CNNPolicy",
    "CropReplayBuffer",
    "cnn_dqn_config",
    "pack_codes",
    "training_setup",
    "unpack_codes",
    "wander_teacher",
]
