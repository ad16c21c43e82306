"""A live-map stand-in for the simulator environment, so every policy runs on a robot unchanged.

A policy is bound by ``policy.reset(env, seed)`` and answers ``act(obs)`` with a frontier row of
``obs["points"]``; some read more from ``env.unwrapped`` (:mod:`frontier4d.policies.registry`): the tours and
``dgcnn`` read ``state`` (the :class:`~frontier4d.mapping.FrontierState`), ``sim.belief`` and
``last_goal_rc``; the cost and weight methods also ``sim.resolution_m`` and the laser range
(``config.sim`` / ``sim.config``).
:class:`LiveMap` presents exactly those, built from the robot's map at every update. What only the
simulator has (the true map that ``ptour`` reads, the robot itself) is not there: reading it is one
:class:`LiveMapError`, which is a ConfigError (one clear line) and an AttributeError (so
``getattr(env, name, default)`` still works).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from frontier4d.config import EnvConfig, SimConfig
from frontier4d.env.explore import frontier_group_sizes
from frontier4d.errors import ConfigError
from frontier4d.mapping import FrontierState


class LiveMapError(ConfigError, AttributeError):
    """A policy read something of the simulator that a robot's live map does not have."""


def _missing(owner: str, name: str) -> LiveMapError:
    return LiveMapError(
        f"this policy reads {owner}.{name}, which only the simulator has (a robot's live map offers state, "
        "sim.belief, sim.resolution_m, sim.config, last_goal_rc and config); use another policy on a robot"
    )


class LiveSim:
    """The ``sim`` of a :class:`LiveMap`: the belief grid (``uint8`` codes of :mod:`frontier4d.grid`), its
    resolution in metres per cell and the :class:`~frontier4d.config.SimConfig` the policy assumes
    (robot radius, laser)."""

    def __init__(self, config: SimConfig) -> None:
        self.config = config
        self.resolution_m = float(config.resolution_m)
        self.belief: np.ndarray | None = None

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        raise _missing("sim", name)


class LiveMap:
    """What a policy reads from ``env.unwrapped``, for a robot's map (see the module docstring).

    Args:
        config: the environment configuration the policy assumes: ``config.sim`` carries the robot's
            radius, the laser range and field of view, and the policy's resolution (``meter2pixel``).
        seed: seed of ``np_random`` (read by no built-in policy; present for user policies).
    """

    def __init__(self, config: EnvConfig, seed: int = 0) -> None:
        self.config = config
        self.sim = LiveSim(config.sim)
        self.state: FrontierState | None = None
        self.np_random = np.random.default_rng(seed)
        self._last_goal: tuple[int, int] | None = None

    @property
    def unwrapped(self) -> LiveMap:
        return self

    @property
    def last_goal_rc(self) -> tuple[int, int] | None:
        """The previous decision's goal cell ``(row, col)`` on the current belief grid (None before the
        first decision, or when it lies off the grid)."""
        return self._last_goal

    def set_map(
        self, belief: np.ndarray, state: FrontierState, last_goal_rc: tuple[int, int] | None
    ) -> dict[str, np.ndarray]:
        """Bind this update's belief grid and state; returns the observation (:meth:`observation`)."""
        self.sim.belief = belief
        self.state = state
        h, w = belief.shape
        ok = last_goal_rc is not None and 0 <= last_goal_rc[0] < h and 0 <= last_goal_rc[1] < w
        self._last_goal = (int(last_goal_rc[0]), int(last_goal_rc[1])) if ok else None
        return self.observation()

    def observation(self) -> dict[str, np.ndarray]:
        """The ``frontier4d/Explore-v0`` observation of the bound state, unpadded (``N`` = its point
        count; padding never changes a policy's choice): ``points`` ``float32 [N, 4]``, ``frontier_mask``
        and ``valid_mask`` ``int8 [N]``, ``group_size`` ``float32 [N]``."""
        state = self.state
        n = state.n_points
        frontier = np.zeros(n, dtype=np.int8)
        frontier[: state.n_frontier] = 1
        return {
            "points": np.ascontiguousarray(state.points, dtype=np.float32),
            "frontier_mask": frontier,
            "valid_mask": np.ones(n, dtype=np.int8),
            "group_size": frontier_group_sizes(state, n),
        }

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name.startswith("_"):
            raise AttributeError(name)
        raise _missing("env", name)
