"""Experience replay of compact, variable-size clouds (paper Sec. IV-D: "the tuple (X_t, f_t, X_t+1, r_t+1)
is saved in a replay buffer").

Each transition stores only the valid rows of the state and of the next state (``[n, 4]`` float32 or
float16) plus their frontier counts, never the padded ``N_max`` arrays. ``discount`` is ``gamma**n`` of
the n-step return the reward sums (``gamma`` for one-step transitions). A sampled batch is padded to its
own largest cloud by :func:`frontier4d.nets.collate`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from frontier4d.errors import CheckpointError, ConfigError


@dataclass
class Sample:
    """A sampled minibatch (numpy; the learner collates and moves it to its device)."""

    obs: list[tuple[np.ndarray, int]]
    actions: np.ndarray
    rewards: np.ndarray
    next_obs: list[tuple[np.ndarray, int]]
    terminated: np.ndarray
    discounts: np.ndarray


class ReplayBuffer:
    """A ring buffer of ``capacity`` transitions (paper Table 1: 50,000)."""

    def __init__(self, capacity: int, dtype: str = "float32") -> None:
        if capacity < 1:
            raise ConfigError(f"replay capacity must be >= 1, got {capacity}")
        if dtype not in ("float32", "float16"):
            raise ConfigError(f"replay dtype must be float32 or float16, got {dtype!r}")
        self.capacity = int(capacity)
        self.dtype = np.dtype(dtype)
        self._obs: list[np.ndarray | None] = [None] * self.capacity
        self._next: list[np.ndarray | None] = [None] * self.capacity
        self._obs_nf = np.zeros(self.capacity, dtype=np.int64)
        self._next_nf = np.zeros(self.capacity, dtype=np.int64)
        self._actions = np.zeros(self.capacity, dtype=np.int64)
        self._rewards = np.zeros(self.capacity, dtype=np.float32)
        self._terminated = np.zeros(self.capacity, dtype=bool)
        self._discounts = np.zeros(self.capacity, dtype=np.float32)
        self.pos = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs: np.ndarray, obs_nf: int, action: int, reward: float, next_obs: np.ndarray,
            next_nf: int, terminated: bool, discount: float) -> None:
        if not 0 <= action < obs_nf:
            raise ConfigError(f"replay: action {action} outside the {obs_nf} frontier rows")
        i = self.pos
        self._obs[i] = np.ascontiguousarray(obs, dtype=self.dtype)
        self._next[i] = np.ascontiguousarray(next_obs, dtype=self.dtype)
        self._obs_nf[i], self._next_nf[i] = obs_nf, next_nf
        self._actions[i], self._rewards[i] = action, reward
        self._terminated[i], self._discounts[i] = terminated, discount
        self.pos = (self.pos + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> Sample:
        if self.size == 0:
            raise ConfigError("replay: cannot sample from an empty buffer")
        idx = rng.integers(0, self.size, size=batch_size)
        return Sample(
            obs=[(self._obs[i].astype(np.float32), int(self._obs_nf[i])) for i in idx],
            actions=self._actions[idx].copy(),
            rewards=self._rewards[idx].copy(),
            next_obs=[(self._next[i].astype(np.float32), int(self._next_nf[i])) for i in idx],
            terminated=self._terminated[idx].copy(),
            discounts=self._discounts[idx].copy(),
        )

    def mean_points(self) -> float:
        if self.size == 0:
            return 0.0
        return float(np.mean([self._obs[i].shape[0] for i in range(self.size)]))

    # ---- persistence (npz, no pickle) ----
    def save(self, path: str | Path) -> None:
        """Write the buffer to ``path`` (an ``.npz``; the caller makes the write atomic)."""
        n = self.size
        obs = [self._obs[i] for i in range(n)]
        nxt = [self._next[i] for i in range(n)]
        empty = np.zeros((0, 4), dtype=self.dtype)
        np.savez(
            path,
            capacity=np.int64(self.capacity), pos=np.int64(self.pos), size=np.int64(n),
            dtype=np.array(self.dtype.name),
            obs_points=np.concatenate(obs) if n else empty,
            obs_len=np.array([o.shape[0] for o in obs], dtype=np.int64),
            next_points=np.concatenate(nxt) if n else empty,
            next_len=np.array([o.shape[0] for o in nxt], dtype=np.int64),
            obs_nf=self._obs_nf[:n], next_nf=self._next_nf[:n], actions=self._actions[:n],
            rewards=self._rewards[:n], terminated=self._terminated[:n], discounts=self._discounts[:n],
        )

    @classmethod
    def load(cls, path: str | Path) -> ReplayBuffer:
        try:
            with np.load(path, allow_pickle=False) as z:
                buf = cls(int(z["capacity"]), str(z["dtype"]))
                n = int(z["size"])
                o_split = np.cumsum(z["obs_len"])[:-1]
                n_split = np.cumsum(z["next_len"])[:-1]
                obs = np.split(z["obs_points"], o_split) if n else []
                nxt = np.split(z["next_points"], n_split) if n else []
                for i in range(n):
                    buf._obs[i], buf._next[i] = obs[i], nxt[i]
                buf._obs_nf[:n], buf._next_nf[:n] = z["obs_nf"], z["next_nf"]
                buf._actions[:n], buf._rewards[:n] = z["actions"], z["rewards"]
                buf._terminated[:n], buf._discounts[:n] = z["terminated"], z["discounts"]
                buf.size, buf.pos = n, int(z["pos"])
        except (OSError, KeyError, ValueError) as exc:
            raise CheckpointError(f"cannot read replay buffer {path}: {exc}") from exc
        return buf
