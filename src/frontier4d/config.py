"""Frozen configuration dataclasses. Defaults are the paper's Table 1 (Li et al.) unless stated.

Units are part of every field name (``_m``, ``_deg``, ``_m2``). Configs are immutable; derive variants
with :func:`dataclasses.replace`. :func:`to_dict` / :func:`from_dict` give the JSON form saved with runs.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from frontier4d.errors import ConfigError


@dataclass(frozen=True)
class SimConfig:
    """The HouseExpo / PseudoSLAM simulator settings (paper Table 1, "HouseExpo" column)."""

    meter2pixel: int = 16
    """Simulator resolution in cells per metre (Table 1: 16). Cell size = 1 / meter2pixel metres."""
    robot_radius_m: float = 0.15
    """Radius of the robot's disc (Table 1: 0.15 m); a move that would put it into an obstacle is refused."""
    linear_step_m: float = 0.3
    """Length of one forward command (Table 1: 0.3 m)."""
    angular_step_deg: float = 15.0
    """Size of one rotate command (Table 1: 15 degrees)."""
    laser_range_m: float = 2.0
    """Maximum laser range (Table 1: 2 m)."""
    laser_fov_deg: float = 180.0
    """Laser field of view, centred on the heading (Table 1: 180 degrees)."""
    laser_resolution_deg: float = 1.0
    """Angle between consecutive beams (HouseExpo default: 1 degree)."""
    laser_noise_sigma_m: float = 0.02
    """Standard deviation of the Gaussian range noise (paper Sec. V-A: 0.02 m)."""
    start_rotation_scan: bool = True
    """Rotate 360 degrees at the start pose, scanning after every angular step (paper Sec. V-A)."""
    outer_pad_cells: int = 1
    """Obstacle ring the simulator adds around every ground-truth grid so rays and robot stay inside."""
    explorable: str = "reachable"
    """Which free cells the explored ratio counts (:data:`EXPLORABLE`): ``"reachable"`` = every free cell
    of the start's ground-truth free component (the paper's definition); ``"observable"`` = those of them
    the laser sees from some pose the robot's disc can reach (:mod:`frontier4d.sim.visibility`; real
    maps hold free cells seen only through gaps narrower than the robot); ``"nearby"`` = those observable
    cells within two robot radii of such a pose (without what a long-range laser sees only through gaps
    narrower than the robot or deep under furniture: the rooms the robot can enter)."""

    @property
    def resolution_m(self) -> float:
        """Cell size in metres."""
        return 1.0 / self.meter2pixel

    @property
    def angular_step_rad(self) -> float:
        return math.radians(self.angular_step_deg)

    def validate(self) -> SimConfig:
        check_field_types(self)
        _positive(
            self,
            "meter2pixel",
            "robot_radius_m",
            "linear_step_m",
            "angular_step_deg",
            "laser_range_m",
            "laser_fov_deg",
            "laser_resolution_deg",
        )
        if not (self.laser_noise_sigma_m >= 0 and math.isfinite(self.laser_noise_sigma_m)):
            raise ConfigError(
                f"SimConfig.laser_noise_sigma_m must be finite and >= 0, got {self.laser_noise_sigma_m}"
            )
        if self.outer_pad_cells < 0:
            raise ConfigError(f"SimConfig.outer_pad_cells must be >= 0, got {self.outer_pad_cells}")
        if self.laser_fov_deg > 360:
            raise ConfigError(f"laser_fov_deg must be <= 360, got {self.laser_fov_deg}")
        if self.explorable not in EXPLORABLE:
            raise ConfigError(
                f"SimConfig.explorable must be one of {', '.join(EXPLORABLE)}, got {self.explorable!r}"
            )
        return self


EXPLORABLE: tuple[str, ...] = ("reachable", "observable", "nearby")
"""The explored-ratio definitions of ``SimConfig.explorable``."""


@dataclass(frozen=True)
class StateConfig:
    """How the belief map becomes the 4D point cloud (paper Sec. IV-B, Algorithm 1)."""

    inflate_obstacles: bool = True
    """Walkable = belief-free and at least robot_radius_m from every belief-occupied cell (C-space)."""
    voxel_size_m: float | None = None
    """Optional voxel down-sampling of the cloud (metres per voxel); None = every contour cell (paper)."""
    min_frontier_cells: int = 1
    """Frontier groups of fewer cells are no frontier (they join the obstacle set; explore_lite's
    min_frontier_size; :mod:`frontier4d.mapping.frontier_filter`). 1 = every group (paper)."""
    sliver_max_cells: int = 0
    """Frontier groups of at most this many cells next to a known wall are kept only with at least
    ``sliver_min_gain_m2`` of connected unknown area behind them (the slivers real scans leave along
    ragged walls). 0 = no such rule (paper)."""
    sliver_gain_radius_m: float = 0.5
    """How far around a sliver its unknown area is counted."""
    sliver_min_gain_m2: float = 0.1
    """The unknown area a sliver by a wall needs behind it to stay a frontier."""


@dataclass(frozen=True)
class NavConfig:
    """A* + path tracking that carries out one frontier decision (paper Sec. V-A)."""

    replan_distance_m: float = 0.5
    """Replan when the robot is farther than this from the nearest unvisited path point."""
    goal_tolerance_m: float = 0.3
    """The goal counts as reached when the robot centre is within this distance of it."""
    heading_tolerance_deg: float = 7.5
    """Rotate (in angular steps) until the heading error is at most this, then step forward."""
    map_change_stop_m2: float = 1.0
    """The paper's stop rule: end a decision once this much new area (m^2) has been discovered."""
    max_steps_per_decision: int = 400
    """Primitive-command budget of one decision."""
    lattice_escape: bool = False
    """Before a decision ends ``"stuck"``, search the robot's motion lattice for a way through
    (:mod:`frontier4d.planning.follower`, rule 4: C-space channels one or two cells wide); off = the
    paper's tracker."""

    def validate(self) -> NavConfig:
        check_field_types(self)
        for n in ("replan_distance_m", "heading_tolerance_deg"):
            if not is_positive_number(getattr(self, n)):
                raise ConfigError(f"NavConfig.{n} must be a number > 0, got {getattr(self, n)!r}")
        tol = self.goal_tolerance_m
        if not (is_positive_number(tol) or (is_real(tol) and tol == 0)):
            raise ConfigError(f"NavConfig.goal_tolerance_m must be a number >= 0, got {tol!r}")
        stop = self.map_change_stop_m2
        if not (is_positive_number(stop) or stop == math.inf):
            raise ConfigError(f"NavConfig.map_change_stop_m2 must be > 0 (inf: never stop), got {stop!r}")
        check_count("NavConfig.max_steps_per_decision", self.max_steps_per_decision)
        return self


@dataclass(frozen=True)
class RewardConfig:
    """Paper Eq. 4-5: r = w_area * r_area + w_frontier * r_frontier + r_action * n_commands."""

    area_weight_per_m2: float = 0.1
    """Reward per square metre of newly discovered area (r_area)."""
    frontier_weight: float = 1.0
    """Reward when the number of frontier groups dropped (r_frontier, Eq. 5)."""
    action_penalty: float = -0.02
    """Reward added for every primitive movement command (r_action)."""


@dataclass(frozen=True)
class EnvConfig:
    """The decision-level exploration environment (one action = one frontier choice)."""

    sim: SimConfig = field(default_factory=SimConfig)
    state: StateConfig = field(default_factory=StateConfig)
    nav: NavConfig = field(default_factory=NavConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    explored_ratio_goal: float = 0.95
    """An episode terminates once this fraction of the reachable free space is known (paper: 95%)."""
    max_decisions: int = 1500
    """Truncate an episode after this many frontier decisions."""
    max_points: int = 8192
    """N_max: size of the padded point array in the observation; exceeding it is an error."""
    sensor_randomization: bool = False
    """Draw the laser and the robot's radius anew for every episode (:func:`sample_sensor`; for training
    one policy for several robots); False = ``sim`` as given (paper)."""
    blacklist_failed_goals: bool = True
    """After a decision ends "stuck" or "unreachable", the frontier cells around its goal are blacklisted
    (:mod:`frontier4d.mapping.blacklist`): moved from the frontier set to the obstacle set (b = 0), so no
    policy picks a frontier the path tracker has just failed to reach (explore_lite-style)."""
    blacklist_radius_m: float | None = 0.3
    """A failed goal blacklists the cells within this distance of it (explore_lite: a few cells around a
    failed goal); None = the goal's whole frontier group, for good (the rule before, which can end an
    episode on a real map after one stuck decision)."""
    blacklist_block_m: float | None = 0.15
    """After a "stuck" decision, paths may not cross the disc of this radius around the path point one
    linear step beyond where the robot stopped (the passage it could not get through), until the entry
    is retried; None = block nothing."""
    blacklist_watch_m: float = 1.0
    """Half-size (m) of the square around a blacklisted goal watched for newly known cells."""
    blacklist_retry: bool = True
    """Retry a blacklisted goal (drop its entry) once new cells became known within
    ``blacklist_watch_m`` of it: the map there has changed, so it may be reachable now."""

    @classmethod
    def real_map(cls, **fields: Any) -> EnvConfig:
        """The settings for real SLAM maps (issue 27): success counts the nearby observable free cells
        (``sim.explorable = "nearby"``: what the laser sees from poses the robot can reach, within two
        robot radii of one), frontier groups under 8 cells (0.5 m, as the tour planners' ``min_cells``)
        and slivers of up to 12 cells by a known wall without 0.1 m^2 of unknown behind them are no
        frontier, the path tracker searches its motion lattice before it gives up (``nav.lattice_escape``),
        and the observation and episode are sized for buildings of ~1,000 m^2 (32,768 points, 4,000
        decisions). The blacklist is the default one. ``fields`` override any ``EnvConfig`` field
        (``sim`` / ``state`` / ``nav`` replace the preset's sub-configs as given). On the command line:
        ``--env sim.explorable=nearby --env state.min_frontier_cells=8 --env state.sliver_max_cells=12
        --env nav.lattice_escape=true --max-points 32768 --max-decisions 4000``."""
        preset: dict[str, Any] = {
            "sim": SimConfig(explorable="nearby"),
            "state": StateConfig(min_frontier_cells=8, sliver_max_cells=12),
            "nav": NavConfig(lattice_escape=True),
            "max_points": 32768,
            "max_decisions": 4000,
        }
        return cls(**{**preset, **fields}).validate()

    def validate(self) -> EnvConfig:
        """``self``, or a ConfigError naming the first field that no environment can run with."""
        check_field_types(self)
        for name, cls in (
            ("sim", SimConfig),
            ("state", StateConfig),
            ("nav", NavConfig),
            ("reward", RewardConfig),
        ):
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(
                    f"EnvConfig.{name} must be a {cls.__name__}, got {type(getattr(self, name)).__name__}"
                )
        self.sim.validate()
        voxel = self.state.voxel_size_m
        if voxel is not None and not is_positive_number(voxel):
            raise ConfigError(f"StateConfig.voxel_size_m must be > 0 or None, got {voxel!r}")
        check_field_types(self.state)
        check_count("StateConfig.min_frontier_cells", self.state.min_frontier_cells)
        if self.state.sliver_max_cells < 0:
            raise ConfigError(f"StateConfig.sliver_max_cells must be >= 0, got {self.state.sliver_max_cells}")
        for n in ("sliver_gain_radius_m", "sliver_min_gain_m2"):
            v = getattr(self.state, n)
            if not (is_positive_number(v) or v == 0):
                raise ConfigError(f"StateConfig.{n} must be a number >= 0, got {v!r}")
        self.nav.validate()
        for n in ("area_weight_per_m2", "frontier_weight", "action_penalty"):
            v = getattr(self.reward, n)
            if not (is_real(v) and math.isfinite(v)):
                raise ConfigError(f"RewardConfig.{n} must be a finite number, got {v!r}")
        goal = self.explored_ratio_goal
        if not is_positive_number(goal) or goal > 1:
            raise ConfigError(f"EnvConfig.explored_ratio_goal must be in (0, 1], got {goal!r}")
        radius = self.blacklist_radius_m
        if radius is not None and not (is_positive_number(radius) or (is_real(radius) and radius == 0)):
            raise ConfigError(f"EnvConfig.blacklist_radius_m must be a number >= 0 or None, got {radius!r}")
        block = self.blacklist_block_m
        if block is not None and not (is_positive_number(block) or (is_real(block) and block == 0)):
            raise ConfigError(f"EnvConfig.blacklist_block_m must be a number >= 0 or None, got {block!r}")
        watch = self.blacklist_watch_m
        if not (is_positive_number(watch) or (is_real(watch) and watch == 0)):
            raise ConfigError(f"EnvConfig.blacklist_watch_m must be a number >= 0, got {watch!r}")
        check_count("EnvConfig.max_decisions", self.max_decisions)
        check_count("EnvConfig.max_points", self.max_points)
        return self


SENSORS: tuple[tuple[str, float, float, float], ...] = (
    ("paper 2 m / 180 deg", 180.0, 2.0, 2.0),
    ("360 deg 3.5 m", 360.0, 3.5, 3.5),
    ("360 deg 8-12 m", 360.0, 8.0, 12.0),
)
"""The lasers :func:`sample_sensor` draws from: (name, FOV deg, lowest range m, highest range m); the
paper's laser, a 360-degree 3.5 m lidar (TurtleBot3's LDS) and a 360-degree 8-12 m lidar."""

ROBOT_RADIUS_RANGE_M: tuple[float, float] = (0.12, 0.22)
"""The robot radii :func:`sample_sensor` draws from (uniform, metres)."""


def sample_sensor(sim: SimConfig, rng: np.random.Generator) -> SimConfig:
    """``sim`` with a laser drawn uniformly from :data:`SENSORS` (its range uniform in the sensor's
    interval) and a robot radius uniform in :data:`ROBOT_RADIUS_RANGE_M`; three draws from ``rng``."""
    _, fov, lo, hi = SENSORS[int(rng.integers(len(SENSORS)))]
    rng_m = float(rng.uniform(lo, hi))
    radius = float(rng.uniform(*ROBOT_RADIUS_RANGE_M))
    return dataclasses.replace(sim, laser_fov_deg=fov, laser_range_m=rng_m, robot_radius_m=radius)


def _positive(cfg: Any, *names: str) -> None:
    for n in names:
        v = getattr(cfg, n)
        if not (v > 0 and math.isfinite(v)):
            raise ConfigError(f"{type(cfg).__name__}.{n} must be finite and > 0, got {v!r}")


def is_real(v: Any) -> bool:
    """An int or float (numpy ones included), not a bool; it may be infinite or NaN."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def is_positive_number(v: Any) -> bool:
    """A finite real number > 0 (int or float, numpy ones included), not a bool; an int too large for a
    float (``math.isfinite`` cannot take it) is not one."""
    try:
        return is_real(v) and math.isfinite(v) and v > 0
    except OverflowError:
        return False


def check_int(name: str, value: Any, minimum: int, maximum: int | None = None) -> int:
    """``value`` if it is an ``int`` (not a ``bool``) of at least ``minimum`` (and at most ``maximum``),
    else a ConfigError naming ``name``: the check of every integer argument of the Python API (trials,
    workers, seed, ...)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if maximum is not None and value > maximum:
        raise ConfigError(f"{name} must be at most {maximum}, got {value!r}")
    return value


def check_count(name: str, value: Any) -> None:
    """ConfigError unless ``value`` is an integer >= 1 (a numpy integer too, not a bool): a config field
    that counts something."""
    if not (isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)) and value >= 1):
        raise ConfigError(f"{name} must be an integer >= 1, got {value!r}")


MAX_TRIALS = 100_000
"""The most start poses per map one run takes (the paper uses 100): a typo of a few more digits must not
leave the command building a job list for hours."""


_SCALAR_TYPES: dict[str, tuple[type, ...]] = {
    "int": (int, np.integer),
    "float": (int, float, np.integer, np.floating),
    "bool": (bool, np.bool_),
    "str": (str,),
}


def check_field_types(cfg: Any) -> None:
    """ConfigError naming the first field of the dataclass ``cfg`` annotated ``int``, ``float``, ``bool``
    or ``str`` (or one of them ``| None``) whose value is not of that type (``True`` is not an int,
    ``1.5`` is not an int, ``1`` is a float); other annotations are left to ``validate``."""
    for f in dataclasses.fields(cfg):
        ann = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
        optional = ann.endswith(" | None")
        base = ann.removesuffix(" | None")
        if base not in _SCALAR_TYPES:
            continue
        v = getattr(cfg, f.name)
        if v is None and optional:
            continue
        ok = isinstance(v, _SCALAR_TYPES[base]) and (base == "bool" or not isinstance(v, (bool, np.bool_)))
        if not ok:
            raise ConfigError(
                f"{type(cfg).__name__}.{f.name} must be {'an' if base == 'int' else 'a'} {base}, got {v!r}"
            )


def number_tuple(owner: str, value: Any, kind: type = int) -> tuple:
    """``value`` (a JSON list) as a tuple of ``kind`` (int or float) for the field ``owner`` (e.g.
    ``"NetConfig.edge_widths"``); anything else (a string, a bool, a fraction for an int) is a ConfigError."""
    ok = isinstance(value, (list, tuple)) and all(
        is_real(v) and (kind is float or float(v).is_integer()) for v in value
    )
    if not ok:
        what = "integers" if kind is int else "numbers"
        raise ConfigError(f"{owner} must be a list of {what}, got {value!r}")
    return tuple(kind(v) for v in value)


def check_fields(cls: type, data: dict) -> None:
    """ConfigError naming every key of ``data`` that is not a field of the dataclass ``cls`` (or saying
    ``data`` is not a JSON object at all)."""
    if not isinstance(data, dict):
        raise ConfigError(f"a {cls.__name__} must be a JSON object of its fields, got {type(data).__name__}")
    unknown = set(data) - {f.name for f in dataclasses.fields(cls)}
    if unknown:
        raise ConfigError(f"unknown {cls.__name__} field(s): {', '.join(sorted(unknown))}")


def to_dict(cfg: Any) -> dict:
    """A JSON-serialisable dict of a (nested) config dataclass (numpy scalars as Python numbers)."""
    return dataclasses.asdict(cfg, dict_factory=lambda items: {k: _plain(v) for k, v in items})


def _plain(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


RECORDED_BEFORE: dict[str, Any] = {
    "sim.explorable": "reachable",
    "state.min_frontier_cells": 1,
    "state.sliver_max_cells": 0,
    "state.sliver_gain_radius_m": 0.5,
    "state.sliver_min_gain_m2": 0.1,
    "sensor_randomization": False,
    "blacklist_radius_m": None,
    "blacklist_block_m": None,
    "blacklist_watch_m": 1.0,
    "blacklist_retry": False,
    "nav.lattice_escape": False,
}
"""``EnvConfig`` fields (dotted paths) added after runs were first recorded, each with the value that
behaves as the code did before the field existed. A run record (``run.json``, ``oracle.json``) written
before a field existed is read as if it held this value (:func:`with_recorded_before`), so such a run
resumes with those settings and is refused with others. A new field whose default changes episodes
must be listed here with its old behaviour's value."""


def with_recorded_before(record: Any, prefix: str = "") -> Any:
    """A copy of a recorded config dict (``to_dict`` output, at dotted ``prefix``: ``""`` for an
    ``EnvConfig``, ``"sim."`` for a ``SimConfig``) with every :data:`RECORDED_BEFORE` field it lacks
    filled in. Anything but a dict is returned as it is."""
    if not isinstance(record, dict):
        return record
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in record.items()}
    for path, value in RECORDED_BEFORE.items():
        if not path.startswith(prefix):
            continue
        *parents, leaf = path[len(prefix) :].split(".")
        node = out
        for key in parents:
            node = node.get(key)
            if not isinstance(node, dict):
                break
        else:
            node.setdefault(leaf, value)
    return out


def from_dict(cls: type, data: dict) -> Any:
    """Rebuild a (nested) config dataclass from :func:`to_dict` output; unknown keys are an error."""
    check_fields(cls, data)
    kwargs = {}
    for key, value in data.items():
        sub = _NESTED.get((cls.__name__, key))
        kwargs[key] = from_dict(sub, value) if sub is not None and isinstance(value, dict) else value
    return cls(**kwargs)


_NESTED = {
    ("EnvConfig", "sim"): SimConfig,
    ("EnvConfig", "state"): StateConfig,
    ("EnvConfig", "nav"): NavConfig,
    ("EnvConfig", "reward"): RewardConfig,
}
