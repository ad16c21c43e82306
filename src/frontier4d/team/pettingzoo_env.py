"""The team as a PettingZoo AEC environment: the robot whose decision ended acts next.

:class:`TeamExploreAEC` wraps a :class:`~frontier4d.team.env.TeamExploreEnv`. Agents are ``robot_0`` ..
``robot_{K-1}``; ``agent_selection`` is the robot the team env asks for a frontier; an agent's
observation is the team env's observation from its last turn with an ``action_mask`` (``int8``, 1 at the
frontier rows, PettingZoo's convention) added, zeros before its first turn; its action a frontier row.
The reward is the team's (every agent gets the step's reward: a cooperative task). When the episode
ends, every agent is terminated (or truncated) and, as PettingZoo requires, steps once more with
``None`` to leave.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv

from frontier4d.errors import Frontier4DWarning
from frontier4d.team.env import RESET_OPTIONS, TeamExploreEnv


class TeamExploreAEC(AECEnv):
    """PettingZoo AEC view of :class:`TeamExploreEnv` (module docstring); arguments as that env's."""

    metadata = {
        "render_modes": ["rgb_array"],
        "name": "frontier4d_team_explore_v0",
        "is_parallelizable": False,
    }

    def __init__(self, *args: Any, render_mode: str | None = None, **kwargs: Any) -> None:
        super().__init__()
        self.env = TeamExploreEnv(*args, render_mode=render_mode, **kwargs)
        self.render_mode = render_mode
        self.possible_agents = [f"robot_{i}" for i in range(self.env.n_robots)]
        n = self.env.config.max_points
        self._obs_space = spaces.Dict(
            {**self.env.observation_space.spaces, "action_mask": spaces.MultiBinary(n)}
        )
        self._act_space = spaces.Discrete(n)
        self._last_obs: dict[str, dict[str, np.ndarray]] = {}

    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Space:
        return self._act_space

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        """Reset the team env; ``options`` as its reset's, other keys are left out with a warning
        (PettingZoo's API test passes one)."""
        if isinstance(options, dict) and set(options) - set(RESET_OPTIONS):
            extra = ", ".join(sorted(map(repr, set(options) - set(RESET_OPTIONS))))
            warnings.warn(
                f"reset option(s) {extra} left out; the team env takes {', '.join(RESET_OPTIONS)}",
                Frontier4DWarning,
                stacklevel=2,
            )
            options = {k: v for k, v in options.items() if k in RESET_OPTIONS}
        obs, info = self.env.reset(seed=seed, options=options)
        self.agents = list(self.possible_agents)
        self.rewards = {a: 0.0 for a in self.agents}
        self._cumulative_rewards = {a: 0.0 for a in self.agents}
        self.terminations = {a: False for a in self.agents}
        self.truncations = {a: False for a in self.agents}
        self.infos = {a: {} for a in self.agents}
        blank = {k: np.zeros(s.shape, dtype=s.dtype) for k, s in self._obs_space.spaces.items()}
        self._last_obs = {a: blank for a in self.agents}
        self._take(obs, info)
        if self.env.ended:
            self._end(terminated=True)

    def _take(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        agent = f"robot_{self.env.current_robot}"
        self.agent_selection = agent
        self._last_obs[agent] = {**obs, "action_mask": obs["frontier_mask"].copy()}
        self.infos[agent] = {k: v for k, v in info.items() if k != "episode_trace"}

    def _end(self, terminated: bool) -> None:
        for a in self.agents:
            self.terminations[a] = terminated
            self.truncations[a] = not terminated

    def observe(self, agent: str) -> dict[str, np.ndarray]:
        return self._last_obs[agent]

    def step(self, action: Any) -> None:
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            self._was_dead_step(action)
            return
        self._cumulative_rewards[agent] = 0.0
        obs, reward, terminated, truncated, info = self.env.step(action)
        for a in self.agents:
            self.rewards[a] = reward
        self._take(obs, info)
        if terminated or truncated:
            self._end(terminated)
        self._accumulate_rewards()

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


def team_aec_env(*args: Any, **kwargs: Any) -> TeamExploreAEC:
    """PettingZoo's ``env()`` constructor convention: :class:`TeamExploreAEC` (arguments as
    :class:`TeamExploreEnv`'s)."""
    return TeamExploreAEC(*args, **kwargs)
