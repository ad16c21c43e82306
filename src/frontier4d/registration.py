"""Gymnasium ids of the frontier4d environments, registered when :mod:`frontier4d` is imported.

Only the ids and their ``"module:Class"`` entry points are registered here, so ``import frontier4d``
loads no environment code; ``gymnasium.make("frontier4d/Explore-v0")`` imports it on first use.
"""

from __future__ import annotations

import gymnasium as gym

ENV_IDS: dict[str, str] = {
    "frontier4d/Explore-v0": "frontier4d.env.explore:ExploreEnv",
    "frontier4d/LocalExplore-v0": "frontier4d.env.local:LocalExploreEnv",
    "frontier4d/TeamExplore-v0": "frontier4d.team.env:TeamExploreEnv",
}


def register_envs() -> list[str]:
    """Register every frontier4d environment id with Gymnasium (idempotent); returns the ids."""
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)
    return list(ENV_IDS)
