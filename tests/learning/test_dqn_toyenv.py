"""A synthetic "identity" task with the ExploreEnv observation format, used by the DQN tests.

Every step shows a fresh cloud of 3-8 frontier and 5-15 obstacle points (rows: frontier first, then
obstacles, then zero padding; (x, y, b, d)); reward 1 for choosing the frontier point of largest x, else 0.
Episodes last ``horizon`` decisions and then *terminate*.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

N_MAX = 32


class MaxXEnv(gym.Env):
    def __init__(self, horizon: int = 3, n_max: int = N_MAX) -> None:
        self.horizon, self.n_max = horizon, n_max
        self.observation_space = spaces.Dict(
            {
                "points": spaces.Box(-np.inf, np.inf, (n_max, 4), np.float32),
                "frontier_mask": spaces.MultiBinary(n_max),
                "valid_mask": spaces.MultiBinary(n_max),
            }
        )
        self.action_space = spaces.Discrete(n_max)
        self._best = 0

    def _obs(self) -> dict:
        r = self.np_random
        nf, no = int(r.integers(3, 9)), int(r.integers(5, 16))
        n = nf + no
        pts = np.zeros((self.n_max, 4), np.float32)
        pts[:n, :2] = r.uniform(-4, 4, size=(n, 2)) + self._offset
        pts[:nf, 2] = 1.0
        pts[:n, 3] = r.uniform(0.5, 10, size=n)
        self._best = int(np.argmax(pts[:nf, 0]))
        self._nf = nf
        fm = np.zeros(self.n_max, np.int8)
        fm[:nf] = 1
        vm = np.zeros(self.n_max, np.int8)
        vm[:n] = 1
        return {"points": pts, "frontier_mask": fm, "valid_mask": vm}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._t = 0
        self._offset = self.np_random.uniform(-50, 50, size=2)
        return self._obs(), self._info()

    def _info(self) -> dict:
        return {
            "explored_ratio": self._t / self.horizon,
            "path_length_m": float(self._t),
            "collisions": 0,
            "n_frontier_points": self._nf,
            "n_frontier_groups": 1,
            "steps": self._t,
        }

    def step(self, action: int):
        if not 0 <= action < self._nf:
            raise ValueError(f"invalid action {action}")
        reward = 1.0 if action == self._best else 0.0
        self._t += 1
        obs = self._obs()
        return obs, reward, self._t >= self.horizon, False, self._info()

    def best_action(self) -> int:
        return self._best


def test_toy_env_contract() -> None:
    env = MaxXEnv()
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    best = env.best_action()
    assert obs["points"][best, 0] == obs["points"][: int(obs["frontier_mask"].sum()), 0].max()
    _, r, term, trunc, _ = env.step(best)
    assert r == 1.0 and not term and not trunc
