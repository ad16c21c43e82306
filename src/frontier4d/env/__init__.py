"""Gymnasium environments. :func:`register_envs` registers every id (done on import)."""

from __future__ import annotations

import gymnasium as gym

from frontier4d.env.explore import DEFAULT_MAPS, ExploreEnv, FrontierActionSpace
from frontier4d.env.starts import sample_start_pose

ENV_IDS: dict[str, str] = {
    "frontier4d/Explore-v0": "frontier4d.env.explore:ExploreEnv",
    "frontier4d/LocalExplore-v0": "frontier4d.env.local:LocalExploreEnv",
}


def register_envs() -> list[str]:
    """Register every frontier4d environment id with Gymnasium (idempotent); returns the ids."""
    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)
    return list(ENV_IDS)


register_envs()

__all__ = [
    "DEFAULT_MAPS",
    "ENV_IDS",
    "ExploreEnv",
    "FrontierActionSpace",
    "register_envs",
    "sample_start_pose",
]
