"""What both exploration environments share (``frontier4d/Explore-v0`` and ``frontier4d/LocalExplore-v0``).

:class:`SimEnvBase` holds the map list and its cache, builds a fresh :class:`~frontier4d.sim.Simulator`
per episode from the env's ``np_random`` (map draw, then the simulator's own seed: start pose and laser
noise), keeps the episode's explored curve (path length vs explored ratio after every primitive command)
and the path length at which the goal ratio was first reached, builds the ``info`` keys both
environments report and the :class:`EpisodeTrace` of the episode, and refuses a ``step`` after the episode
has ended. The environments differ in their observation, action and reward.

The ``info`` keys both environments report at every ``reset`` and ``step`` are numbers or fixed-shape
float arrays, so Gymnasium's vector environments stack them into numeric arrays, except the one string:

* ``map_name`` (``str``): the episode's map (a vector env stacks it as an object array of strings);
* ``start_pose`` (``float64 [3]``): the episode's start ``(x_m, y_m, theta_rad)`` in the map's metric
  frame;
* ``explored_ratio`` (``float``): the known fraction of the reachable free space;
* ``path_length_m`` (``float``): the robot's path so far, metres;
* ``path_at_goal_m`` (``float``): the path length at which ``explored_ratio`` first reached the goal,
  ``inf`` until it has (:func:`path_at_goal_or_none` turns it into ``float | None``). Not NaN: NaN is
  unequal to itself, and Gymnasium's ``check_env`` compares the ``info`` of two same-seed steps.

The final ``info`` of an episode adds ``episode_trace`` (an :class:`EpisodeTrace` object).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from frontier4d.config import sample_sensor
from frontier4d.errors import ActionError, ConfigError
from frontier4d.maps import OccupancyMap, load_map
from frontier4d.sim import Simulator
from frontier4d.viz.cloud import sim_frame

DEFAULT_MAPS: tuple[str, ...] = tuple(f"generated:{i}" for i in range(16))
"""Built-in training/demo maps when none are given: procedurally generated floor plans."""

RESET_OPTIONS: tuple[str, ...] = ("map", "start_pose")
"""The keys ``reset(options=...)`` takes (both environments)."""


def check_reset_options(options: Any, allowed: tuple[str, ...]) -> Mapping:
    """``options`` of ``reset()`` (None: none) as a mapping holding only ``allowed`` keys; anything else
    is a ConfigError naming the unknown keys and the allowed ones."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ConfigError(f"reset options must be a dict, got {type(options).__name__} {options!r}")
    unknown = sorted(set(options) - set(allowed), key=str)
    if unknown:
        names = ", ".join(map(repr, unknown))
        raise ConfigError(f"unknown reset option(s) {names}; available: {', '.join(allowed)}")
    return options


def path_at_goal_or_none(info: Mapping[str, Any]) -> float | None:
    """``info["path_at_goal_m"]`` as a float, or None when the goal has not been reached (the env reports
    ``inf``; None or NaN from a foreign env count alike) or the key is missing."""
    value = info.get("path_at_goal_m")
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def as_int_action(action) -> int:
    """``int(action)`` for an integral action (an int, a numpy integer, a one-element integer array, a whole
    float); TypeError / ValueError for anything else (a fraction, a bool, a string, ``None``)."""
    if isinstance(action, (bool, np.bool_, str, bytes)):
        raise TypeError(f"not an integer: {action!r}")
    a = int(action)
    if a != action:
        raise ValueError(f"not an integer: {action!r}")
    return a


@dataclass(frozen=True, eq=False)
class EpisodeTrace:
    """What an episode has left behind so far, in the unpadded map's metric frame.

    ``trajectory`` ``float64 [T, 3]``: (x_m, y_m, theta_rad), the start pose and then the pose after every
    primitive command; ``decision_points`` ``[D, 2]``: the robot's position at each frontier decision
    (always empty in ``LocalExplore-v0``, which has none); ``explored_curve`` ``[C, 2]``: (path length m,
    explored ratio) at the start and after every primitive command.

    The final ``info`` of an episode the env ends itself carries it as ``info["episode_trace"]`` (a
    wrapper that cuts an episode, such as Gymnasium's ``TimeLimit``, does so outside the env: read
    ``env.unwrapped.episode_trace()`` then). It is one object rather than
    arrays in ``info`` because the arrays grow during the episode: Gymnasium's vector environments stack
    every array of the per-step ``info`` and would fail on arrays of different lengths, while an object
    is kept as it is.
    """

    trajectory: np.ndarray
    decision_points: np.ndarray
    explored_curve: np.ndarray


def _check_map(spec, where: str) -> None:
    if not isinstance(spec, (str, os.PathLike, OccupancyMap)):
        raise ConfigError(
            f"{where}: a map must be a map spec (a path or string) or an OccupancyMap, "
            f"got {type(spec).__name__} {spec!r}"
        )


class SimEnvBase(gym.Env):
    """Map list, per-episode simulator, goal bookkeeping, shared ``info`` keys and ``rgb_array`` render.

    A subclass sets ``self.config`` (with ``.sim`` and ``.explored_ratio_goal``), calls
    :meth:`_init_maps` in ``__init__`` and :meth:`_start_episode` in ``reset`` (after
    ``super().reset(seed=seed)``), begins ``step`` with :meth:`_check_can_step`, reports every primitive
    command with :meth:`_on_primitive_step` and passes the ``info`` of every step through
    :meth:`_end_of_step`.
    """

    config: Any

    def _init_maps(self, maps: list[str | OccupancyMap] | tuple | None, render_mode: str | None, name: str):
        """Check ``render_mode`` and the map list (``None``: :data:`DEFAULT_MAPS`); ``name`` names the env
        in the error for an empty list."""
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"unsupported render_mode {render_mode!r}; use 'rgb_array' or None")
        self.render_mode = render_mode
        if isinstance(maps, (str, os.PathLike, OccupancyMap)):
            maps = [maps]  # one map, not a sequence of characters
        self._map_specs = list(maps) if maps is not None else list(DEFAULT_MAPS)
        if not self._map_specs:
            raise ConfigError(f"{name} needs at least one map")
        for spec in self._map_specs:
            _check_map(spec, name)
        self._map_cache: dict[str, OccupancyMap] = {}
        self.sim: Simulator | None = None
        self.occ_map: OccupancyMap | None = None

    def _get_map(self, spec: str | OccupancyMap) -> OccupancyMap:
        if isinstance(spec, OccupancyMap):
            return spec
        if spec not in self._map_cache:
            self._map_cache[spec] = load_map(spec, meter2pixel=self.config.sim.meter2pixel)
        return self._map_cache[spec]

    def _start_episode(self, options: dict | None) -> None:
        """The episode's map (``options["map"]``, else drawn uniformly), a new simulator seeded from
        ``np_random``, its reset (``options["start_pose"]`` in the map frame, else a random pose) and a
        fresh explored curve starting at path length 0. Until it succeeds the env has no episode (a failed
        reset is not followed by steps of the previous one)."""
        self.sim = None
        self._ended = False
        options = check_reset_options(options, RESET_OPTIONS)
        if options.get("map") is not None:
            _check_map(options["map"], "reset option 'map'")
            self.occ_map = self._get_map(options["map"])
        else:
            self.occ_map = self._get_map(self._map_specs[int(self.np_random.integers(len(self._map_specs)))])
        sim_config = self.config.sim
        if getattr(self.config, "sensor_randomization", False):  # another laser and robot per episode
            sim_config = sample_sensor(sim_config, self.np_random)
        sim_rng = np.random.default_rng(self.np_random.integers(0, 2**63 - 1))
        sim = Simulator(self.occ_map, sim_config, sim_rng)
        sim.reset(start_pose=options.get("start_pose"))
        self.sim = sim
        self._start_pose_map = self.sim.sim_to_map_pose(self.sim.start_pose)
        self._curve: list[tuple[float, float]] = [(0.0, self.sim.explored_ratio())]
        self._path_at_goal: float | None = None

    def _on_primitive_step(self, sim: Simulator) -> None:
        """After every primitive command: one explored-curve point; the path length at the goal ratio."""
        ratio = sim.explored_ratio()
        self._curve.append((float(sim.path_length_m), float(ratio)))
        if self._path_at_goal is None and ratio >= self.config.explored_ratio_goal:
            self._path_at_goal = float(sim.path_length_m)

    def _check_goal(self) -> bool:
        """Whether the explored ratio has reached the goal (recording the path length the first time)."""
        done = self.sim.explored_ratio() >= self.config.explored_ratio_goal
        if done and self._path_at_goal is None:
            self._path_at_goal = float(self.sim.path_length_m)
        return done

    def _base_info(self) -> dict[str, Any]:
        """The ``info`` keys every environment reports first (module docstring)."""
        sim = self.sim
        return {
            "map_name": self.occ_map.name,
            "start_pose": np.asarray(self._start_pose_map, dtype=np.float64).reshape(3),
            "explored_ratio": float(sim.explored_ratio()),
            "path_length_m": float(sim.path_length_m),
            "path_at_goal_m": math.inf if self._path_at_goal is None else float(self._path_at_goal),
        }

    def _map_trajectory(self) -> np.ndarray:
        """The robot's poses so far, ``float64 [T, 3]`` in the unpadded map's metric frame."""
        sim = self.sim
        traj = np.asarray(sim.trajectory, dtype=np.float64).reshape(-1, 3)
        traj[:, 0], traj[:, 1] = sim.sim_to_map(traj[:, 0], traj[:, 1])
        return traj

    def _explored_curve(self) -> np.ndarray:
        return np.asarray(self._curve, dtype=np.float64).reshape(-1, 2)

    def _decision_array(self) -> np.ndarray:
        """The decision points ``[D, 2]`` of :class:`EpisodeTrace` (none unless a subclass records them)."""
        return np.zeros((0, 2), dtype=np.float64)

    def episode_trace(self) -> EpisodeTrace:
        """The current episode's :class:`EpisodeTrace` (also in the final step's ``info``)."""
        if self.sim is None:
            raise ActionError("call reset() before episode_trace()")
        return EpisodeTrace(self._map_trajectory(), self._decision_array(), self._explored_curve())

    def _check_can_step(self) -> None:
        """ActionError unless an episode is running: none was reset, or the last one has ended."""
        if self.sim is None:
            raise ActionError("call reset() before step()")
        if self._ended:
            raise ActionError("the episode has ended (terminated or truncated); call reset()")

    def _end_of_step(self, info: dict[str, Any], terminated: bool, truncated: bool) -> dict[str, Any]:
        """``info`` of a step; once the episode ends: with ``episode_trace``, and no further steps."""
        if terminated or truncated:
            self._ended = True
            info["episode_trace"] = self.episode_trace()
        return info

    def render(self):
        if self.render_mode != "rgb_array" or self.sim is None:
            return None

        return sim_frame(self.sim)  # the belief, the path so far, the start and the robot
