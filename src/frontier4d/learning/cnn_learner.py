"""The ``cnn`` baseline's learner: double DQN of :class:`~frontier4d.nets.cnnnet.LocalCNN` on
``frontier4d/LocalExplore-v0`` crops (packed 2-bit codes in :class:`CropReplayBuffer`), with the loop of
:func:`frontier4d.learning.training.train`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from frontier4d.env.local import LocalEnvConfig, LocalExploreEnv
from frontier4d.errors import ConfigError
from frontier4d.grid import FREE
from frontier4d.learning.dqn import DQNConfig, DQNLearner
from frontier4d.learning.replay import Sample, TransitionRing
from frontier4d.nets.cnnnet import CNNConfig, LocalCNN
from frontier4d.nets.weights import (
    load_net_weights,
    save_net_weights,
)
from frontier4d.policies.cnn import CNN_FORMAT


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

    if setup not in ("default", "paper"):
        raise ConfigError(f"unknown training setup {setup!r}; available: default, paper")
    env_cfg = LocalEnvConfig()
    net = CNNConfig(crop_px=env_cfg.crop_px)
    maps = list(maps)

    def factory() -> LocalExploreEnv:
        return LocalExploreEnv(maps=maps, config=env_cfg)

    return CNNLearner, net, cnn_dqn_config(), factory
