"""Gymnasium environments; their ids are registered by ``import frontier4d``
(:mod:`frontier4d.registration`)."""

from __future__ import annotations

from frontier4d.env.common import EpisodeTrace, path_at_goal_or_none
from frontier4d.env.explore import (
    DEFAULT_MAPS,
    INVALID_ACTION_MODES,
    ExploreEnv,
    FrontierActionSpace,
    small_observation_config,
)
from frontier4d.env.start_sampling import sample_start_pose
from frontier4d.registration import ENV_IDS, register_envs

__all__ = [
    "DEFAULT_MAPS",
    "ENV_IDS",
    "EpisodeTrace",
    "ExploreEnv",
    "FrontierActionSpace",
    "INVALID_ACTION_MODES",
    "path_at_goal_or_none",
    "register_envs",
    "sample_start_pose",
    "small_observation_config",
]
