"""The local-observation exploration environment ``frontier4d/LocalExplore-v0`` (HouseExpo style).

This is the setting of the paper's *baseline* (Li et al. 2019, HouseExpo's ``RobotExploration-v0``): the
policy sees only a robot-centred, robot-aligned crop of the belief map and answers with a primitive
movement command; there is no frontier, planner or path follower in the loop.

* **Observation.** ``uint8 [S, S]`` belief codes (``FREE`` / ``OCCUPIED`` / ``UNKNOWN`` of
  :mod:`frontier4d.grid`), ``S = round(crop_size_m * crop_px_per_m)`` (4 m at 16 px/m = 64 px by
  default). The robot sits at the centre of the crop and faces *up* (towards row 0); column index grows
  towards the robot's ``theta + 90 deg`` side, which :meth:`Simulator.rotate` ``(+1)`` turns towards
  (with the y-down image convention of :mod:`frontier4d.grid` that is the robot's right hand). Pixel
  ``(i, j)`` shows the belief cell containing the world point at ``forward = (S/2 - i - 0.5) / px_per_m``,
  ``right = (j + 0.5 - S/2) / px_per_m`` metres from the robot (nearest-neighbour sampling); points
  outside the simulator grid read as ``OCCUPIED``. With ``LocalEnvConfig(observation="image")`` the
  same crop is a grey-level image ``uint8 [S, S, 1]`` (channel-last, 0..255: free 255, unknown 128,
  occupied 0, :data:`IMAGE_LEVELS`), the layout Stable-Baselines3's ``CnnPolicy`` takes.
* **Actions.** ``Discrete(3)``: :data:`FORWARD` (0, move ``linear_step_m``), :data:`ROTATE_LEFT` (1,
  ``sim.rotate(-1)``), :data:`ROTATE_RIGHT` (2, ``sim.rotate(+1)``), each followed by a laser scan.
  None is ever forbidden (a forward move into a wall is refused by the simulator and penalised), so
  :meth:`LocalExploreEnv.action_masks` is all True; it is there so that one masked learner (sb3-contrib's
  ``MaskablePPO``) runs on both environments.
* **Reward.** ``area_reward_per_m2 * (newly known free area, m^2) - collision_penalty * [the forward move
  was refused]``.
* **Episode end.** ``terminated`` once the explored ratio reaches ``explored_ratio_goal`` (0.95);
  ``truncated`` after ``max_steps`` commands.

``info`` has the shared keys of :mod:`frontier4d.env.common` (``map_name``, ``start_pose``,
``explored_ratio``, ``path_length_m``, ``path_at_goal_m``: ``inf`` until the goal is reached) and ``steps``,
``collisions``, ``decisions`` (= commands issued), after a step ``collided``; the final step's
``info`` carries the episode's :class:`~frontier4d.env.common.EpisodeTrace` (``episode_trace``; its
``decision_points`` are empty: there are no frontier decisions).

Every random choice (map, start pose, laser noise) comes from ``self.np_random``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from frontier4d.config import EnvConfig, SimConfig
from frontier4d.env.common import SimEnvBase, as_int_action
from frontier4d.env.explore import ExploreEnv
from frontier4d.errors import ActionError, ConfigError
from frontier4d.grid import OCCUPIED, UNKNOWN
from frontier4d.maps import OccupancyMap

FORWARD, ROTATE_LEFT, ROTATE_RIGHT = 0, 1, 2
ACTION_NAMES: tuple[str, ...] = ("forward", "rotate_left", "rotate_right")

LOCAL_ENV_ID = "frontier4d/LocalExplore-v0"

OBSERVATIONS: tuple[str, ...] = ("codes", "image")
"""The observation layouts of :class:`LocalExploreEnv` (``LocalEnvConfig.observation``)."""

IMAGE_LEVELS: np.ndarray = np.array([255, 0, 128], dtype=np.uint8)
"""Grey level of each belief code in the ``"image"`` observation: ``IMAGE_LEVELS[code]`` (``FREE`` = 0 ->
255, ``OCCUPIED`` = 1 -> 0, ``UNKNOWN`` = 2 -> 128)."""


@dataclass(frozen=True)
class LocalEnvConfig:
    """Settings of :class:`LocalExploreEnv` (simulator = the paper's Table 1, as in ExploreEnv)."""

    sim: SimConfig = field(default_factory=SimConfig)
    crop_size_m: float = 4.0
    """Side of the square, robot-centred observation window (HouseExpo-style local map)."""
    crop_px_per_m: int = 16
    """Observation pixels per metre (16 = the simulator resolution: one pixel per cell)."""
    area_reward_per_m2: float = 1.0
    """Reward per square metre of newly known free space."""
    collision_penalty: float = 1.0
    """Subtracted from the reward when a forward command is refused (the robot would hit a wall)."""
    explored_ratio_goal: float = 0.95
    """The episode terminates once this fraction of the reachable free space is known (paper: 95%)."""
    max_steps: int = 4000
    """Truncate after this many primitive commands (greedy frontier exploration of a HouseExpo test map
    needs ~550-1,250 commands to reach 95%, the random frontier method 2,000-6,000)."""
    observation: str = "codes"
    """``"codes"``: ``uint8 [S, S]`` belief codes 0..2 (the HouseExpo layout); ``"image"``: ``uint8 [S, S,
    1]`` grey levels 0..255 (:data:`IMAGE_LEVELS`), for image learners such as SB3's ``CnnPolicy``."""

    @property
    def crop_px(self) -> int:
        return int(round(self.crop_size_m * self.crop_px_per_m))

    def validate(self) -> LocalEnvConfig:
        self.sim.validate()
        if not self.crop_size_m > 0 or int(self.crop_px_per_m) < 1 or self.crop_px < 2:
            raise ConfigError(
                f"LocalEnvConfig: crop_size_m={self.crop_size_m} at crop_px_per_m="
                f"{self.crop_px_per_m} must give a crop of at least 2 px"
            )
        if not 0 < self.explored_ratio_goal <= 1:
            raise ConfigError(
                f"LocalEnvConfig.explored_ratio_goal must be in (0, 1], got {self.explored_ratio_goal}"
            )
        if int(self.max_steps) < 1:
            raise ConfigError(f"LocalEnvConfig.max_steps must be >= 1, got {self.max_steps}")
        if self.collision_penalty < 0:
            raise ConfigError(f"LocalEnvConfig.collision_penalty must be >= 0, got {self.collision_penalty}")
        if self.observation not in OBSERVATIONS:
            raise ConfigError(
                f"LocalEnvConfig.observation must be one of {', '.join(OBSERVATIONS)}, "
                f"got {self.observation!r}"
            )
        return self

    @classmethod
    def from_env_config(cls, env_config: EnvConfig, **overrides: Any) -> LocalEnvConfig:
        """The local env matching a frontier-env configuration: same simulator and explored-ratio goal."""
        return cls(
            sim=env_config.sim, explored_ratio_goal=env_config.explored_ratio_goal, **overrides
        ).validate()


def crop_offsets(size_px: int, px_per_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(forward_m, right_m) of every crop pixel centre, ``float64 [S, S]`` each (module docstring)."""
    idx = np.arange(size_px, dtype=np.float64)
    fwd = (size_px / 2.0 - idx - 0.5) / px_per_m
    right = (idx + 0.5 - size_px / 2.0) / px_per_m
    return np.repeat(fwd[:, None], size_px, axis=1), np.repeat(right[None, :], size_px, axis=0)


def local_crop(
    belief: np.ndarray,
    pose: tuple[float, float, float],
    resolution_m: float,
    offsets: tuple[np.ndarray, np.ndarray],
) -> np.ndarray:
    """The robot-centred, robot-aligned crop of ``belief`` (``uint8 [S, S]``) at ``pose`` (padded metres).

    Pixel centres are rotated into the world frame (``forward`` along the heading, ``right`` along
    ``theta + 90 deg``) and read from the cell that contains them; outside the grid reads ``OCCUPIED``.
    """
    fwd, right = offsets
    x, y, th = pose
    c, s = np.cos(th), np.sin(th)
    wx = x + fwd * c - right * s
    wy = y + fwd * s + right * c
    col = np.floor(wx / resolution_m).astype(np.int64)
    row = np.floor(wy / resolution_m).astype(np.int64)
    h, w = belief.shape
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    out = np.full(fwd.shape, OCCUPIED, dtype=np.uint8)
    out[inside] = belief[row[inside], col[inside]]
    return out


class LocalExploreEnv(SimEnvBase):
    """Primitive-command exploration from a local belief crop (``frontier4d/LocalExplore-v0``).

    Args:
        maps: map specs or :class:`OccupancyMap`\\ s, one drawn uniformly per reset (``None``: the
            generated floor plans of :data:`frontier4d.env.DEFAULT_MAPS`; a single spec: a list of one).
        config: :class:`LocalEnvConfig`.
        render_mode: ``"rgb_array"`` or ``None``.

    Reset options (as ExploreEnv): ``map`` pins the map, ``start_pose`` ``(x_m, y_m, theta_rad)`` in the
    map's metric frame pins the start.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        maps: list[str | OccupancyMap] | tuple | None = None,
        config: LocalEnvConfig | None = None,
        render_mode: str | None = None,
    ):
        if config is not None and not isinstance(config, LocalEnvConfig):
            raise ConfigError(f"config must be a LocalEnvConfig, got {type(config).__name__}")
        self.config = (config if config is not None else LocalEnvConfig()).validate()
        self._init_maps(maps, render_mode, "LocalExploreEnv")
        s = self.config.crop_px
        if self.config.observation == "image":
            self.observation_space = spaces.Box(0, 255, shape=(s, s, 1), dtype=np.uint8)
        else:
            self.observation_space = spaces.Box(0, UNKNOWN, shape=(s, s), dtype=np.uint8)
        self.action_space = spaces.Discrete(3)
        self._offsets = crop_offsets(s, float(self.config.crop_px_per_m))

    @property
    def max_steps(self) -> int:
        """Commands per episode before truncation (the evaluation harness uses it as its step guard)."""
        return int(self.config.max_steps)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._start_episode(options)
        self._check_goal()
        return self.observation(), self._info()

    def step(self, action):
        self._check_can_step()
        try:
            a = as_int_action(action)
        except (TypeError, ValueError):
            raise ActionError(
                f"action must be 0 (forward), 1 (rotate left) or 2 (rotate right), got {action!r}"
            ) from None
        if np.size(action) != 1 or not 0 <= a < 3:
            raise ActionError(
                f"action must be 0 (forward), 1 (rotate left) or 2 (rotate right), got {action!r}"
            )
        sim = self.sim
        known_before = sim.known_free_cells()
        if a == FORWARD:
            res = sim.forward()
        else:
            res = sim.rotate(-1 if a == ROTATE_LEFT else 1)
        cfg = self.config
        new_m2 = (sim.known_free_cells() - known_before) * sim.resolution_m**2
        reward = cfg.area_reward_per_m2 * new_m2 - (cfg.collision_penalty if res.collided else 0.0)
        self._on_primitive_step(sim)
        terminated = self._check_goal()
        truncated = (not terminated) and sim.steps >= cfg.max_steps
        info = self._info()
        info["collided"] = bool(res.collided)
        info = self._end_of_step(info, terminated, truncated)
        return self.observation(), float(reward), bool(terminated), bool(truncated), info

    def observation(self) -> np.ndarray:
        """The current local crop (see the module docstring): belief codes, or grey levels ``[S, S, 1]``
        with ``observation="image"``."""
        crop = local_crop(self.sim.belief, self.sim.pose, self.sim.resolution_m, self._offsets)
        if self.config.observation == "image":
            return IMAGE_LEVELS[crop][:, :, None]
        return crop

    def action_masks(self) -> np.ndarray:
        """``bool [3]``: which movement commands are allowed, always all True (none is forbidden; a
        refused forward move is a legal, penalised action). The interface of sb3-contrib's
        ``MaskablePPO``."""
        return np.ones(3, dtype=bool)

    def _info(self) -> dict[str, Any]:
        sim = self.sim
        return {
            **self._base_info(),
            "steps": int(sim.steps),
            "collisions": int(sim.collisions),
            "decisions": int(sim.steps),
        }


def make_env_from_id(env_id: str, env_config: EnvConfig, **kwargs: Any) -> gym.Env:
    """An evaluation environment by id, configured from the run's :class:`EnvConfig`.

    ``frontier4d/Explore-v0`` -> ``ExploreEnv(config=env_config)``; ``frontier4d/LocalExplore-v0`` ->
    ``LocalExploreEnv`` with the same simulator and explored-ratio goal (other settings: the
    :class:`LocalEnvConfig` defaults, or ``local_config=`` overrides as a dict).
    """

    if env_id == "frontier4d/Explore-v0":
        return ExploreEnv(config=env_config, **kwargs)
    if env_id == LOCAL_ENV_ID:
        overrides = dict(kwargs.pop("local_config", None) or {})
        names = {f.name for f in dataclasses.fields(LocalEnvConfig)} - {"sim", "explored_ratio_goal"}
        bad = set(overrides) - names
        if bad:
            raise ConfigError(f"unknown LocalEnvConfig field(s): {', '.join(sorted(bad))}")
        return LocalExploreEnv(config=LocalEnvConfig.from_env_config(env_config, **overrides), **kwargs)
    raise ConfigError(f"unknown environment id {env_id!r}; available: frontier4d/Explore-v0, {LOCAL_ENV_ID}")
