"""The HouseExpo / PseudoSLAM-style exploration simulator (paper Sec. IV-A, V-A, Table 1).

State: the padded ground truth ``gt``, the belief map (``UNKNOWN`` / ``FREE`` / ``OCCUPIED``) and the robot
pose ``(x, y, theta)`` in the padded grid's metric frame (:mod:`frontier4d.grid`).

Choices (documented contract):

* **Padding.** The ground truth gets ``outer_pad_cells`` obstacle cells on every side, so rays and robot
  stay inside. :meth:`Simulator.map_to_sim` / :meth:`Simulator.sim_to_map` convert between the unpadded
  map's metric frame (what ``reset(start_pose=...)`` takes) and the padded one (``sim.pose``).
* **Laser** (:mod:`frontier4d.sim.raycast`): beams from the robot centre, ``laser_fov_deg`` centred on the
  heading, ``laser_resolution_deg`` apart with both endpoints (181 beams for 180/1; a 360-degree FOV drops
  the duplicate endpoint). Exact DDA traversal; true range = entry distance of the first obstacle cell
  (capped at ``laser_range_m``), measured = true + N(0, sigma) drawn from the simulator's rng; cells
  entered before the measured range become FREE, the hit cell becomes OCCUPIED whenever the beam met an
  obstacle within range.
* **Motion.** ``forward()`` moves ``linear_step_m`` along the heading; ``rotate(+1 | -1)`` turns by
  ``angular_step_deg`` (+1 = towards +y). The configuration space is the ground truth dilated by a disc of
  ``robot_radius_m`` (cell centres within the radius), computed once per map; a forward move whose swept
  centre segment enters a C-space obstacle cell (exact traversal, diagonal corners between two blocked
  cells are blocked) is refused: pose unchanged, ``collisions += 1``. Rotation never collides. Only
  executed forward moves add to ``path_length_m``. After every command (refused or not) the laser scans:
  that is one primitive step (``steps += 1``, one ``trajectory`` entry).
* **Episode start.** ``reset()`` draws a uniform cell of the largest connected C-space-free component
  (robot at the cell centre, heading uniform in ``[-pi, pi)``) or takes the given pose; then the 360-degree
  rotation scan of the paper: scan, rotate by the angular step, scan, ... until a full turn ends at the
  start heading (``360 / angular_step_deg`` rotations, the last one shortened if it does not divide). These
  rotations are *not* counted in ``steps``, ``path_length_m`` or ``trajectory`` (``start_scan_count`` says
  how many scans were taken); ``trajectory[0]`` is the start pose.
* **Explored ratio** = known FREE cells in ``explorable`` / cells of ``explorable``. ``reachable_free``
  is the ground-truth free component of the start cell under 8-connectivity without corner cutting
  between two obstacle cells (the rule rays and motion follow, so every cell the laser can mark FREE lies
  in that component). With ``SimConfig.explorable = "reachable"`` (the paper's definition) ``explorable``
  is ``reachable_free``: cells seen but not reachable by the robot's disc count, and so do cells no pose
  of the robot can see. With ``"observable"`` it is the part of ``reachable_free`` the laser sees from
  some cell of the start's C-space component (:func:`frontier4d.sim.visibility.observable_cells`,
  computed once per map, start component and laser); with ``"nearby"`` the observable cells within two
  robot radii of a cell of that component (:func:`frontier4d.sim.visibility.nearby_cells`).
"""

from __future__ import annotations

import copy as _copy
import math
from dataclasses import dataclass

import numpy as np

from frontier4d.config import SimConfig
from frontier4d.errors import ActionError, ConfigError, MapError, PoseError
from frontier4d.grid import UNKNOWN, world_to_grid, wrap_angle
from frontier4d.maps.occupancy import OccupancyMap
from frontier4d.sim.frames import Frame2D
from frontier4d.sim.raycast import dilate_disc, label_components, scan_numba, segment_blocked_numba
from frontier4d.sim.sim_reference import scan_numpy, segment_blocked_numpy
from frontier4d.sim.visibility import cached_observable_cells

_BACKENDS = {
    "numba": (scan_numba, segment_blocked_numba),
    "numpy": (scan_numpy, segment_blocked_numpy),
}
_TWO_PI = 2.0 * math.pi
_SHARED = ("gt", "_cobst", "cspace_free", "_gt_labels", "_cs_labels", "_start_cells", "_offsets")


@dataclass(frozen=True)
class StepResult:
    """What one primitive command did: whether the move was refused, and how many cells became known."""

    collided: bool
    new_known_cells: int
    new_free_cells: int = 0


class Simulator:
    """A 2-D laser-scanning robot exploring an occupancy grid (HouseExpo / PseudoSLAM semantics).

    Args:
        occ_map: the ground truth at the simulator resolution (``1 / config.meter2pixel`` m per cell).
        config: simulator settings (paper Table 1 defaults).
        rng: the only source of randomness (start pose, laser noise).
        backend: ``"numba"`` (fast kernels) or ``"numpy"`` (the vectorised reference, bit-identical).

    Call :meth:`reset` before moving. Attributes: ``gt`` (padded ground truth, read-only), ``belief``
    (live belief map), ``pose``, ``robot_cell``, ``path_length_m``, ``collisions``, ``steps``,
    ``trajectory``, ``start_pose``, ``start_frame``, ``cspace_free``, ``reachable_free``, ``last_scan``.
    """

    def __init__(
        self, occ_map: OccupancyMap, config: SimConfig, rng: np.random.Generator, backend: str = "numba"
    ) -> None:
        if not isinstance(config, SimConfig):
            raise ConfigError(f"config must be a SimConfig, got {type(config).__name__}")
        config.validate()
        if not isinstance(rng, np.random.Generator):
            raise ConfigError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        if backend not in _BACKENDS:
            raise ConfigError(f"unknown simulator backend {backend!r}; choose from {sorted(_BACKENDS)}")
        if not isinstance(occ_map, OccupancyMap):
            raise MapError(f"occ_map must be an OccupancyMap, got {type(occ_map).__name__}")
        pad = config.outer_pad_cells
        if not isinstance(pad, int) or pad < 1:
            raise ConfigError(f"SimConfig.outer_pad_cells must be an integer >= 1, got {pad!r}")
        res = config.resolution_m
        if abs(occ_map.resolution_m - res) > 1e-9 * res:
            raise ConfigError(
                f"map {occ_map.name or occ_map.source or ''!r} has {occ_map.resolution_m:g} m/cell but "
                f"SimConfig.meter2pixel={config.meter2pixel} needs {res:g} m/cell; load it at that "
                "resolution"
            )
        self.config = config
        self.rng = rng
        self.backend = backend
        self.resolution_m = res
        self.map_name = occ_map.name
        self._pad = pad
        gt = np.pad(np.ascontiguousarray(occ_map.grid, dtype=np.uint8), pad, constant_values=1)
        self.gt = gt
        r_cells = config.robot_radius_m / res
        cobst = np.ascontiguousarray(dilate_disc(gt != 0, r_cells).astype(np.uint8))
        self._cobst = cobst
        self.cspace_free = cobst == 0
        gt_labels, _ = label_components(gt == 0)
        self._gt_labels = gt_labels
        cs_labels, cs_sizes = label_components(self.cspace_free)
        self._cs_labels = cs_labels
        if cs_sizes.size == 0:
            raise MapError(
                f"{occ_map.source or occ_map.name or 'map'}: no cell where the robot's disc "
                f"(radius {config.robot_radius_m} m) fits (free space too narrow or absent)"
            )
        start_cells = np.flatnonzero(cs_labels.reshape(-1) == int(np.argmax(cs_sizes)))
        self._start_cells = start_cells.astype(np.int32) if gt.size < 2**31 else start_cells
        n_beams = int(round(config.laser_fov_deg / config.laser_resolution_deg))
        if config.laser_fov_deg < 360.0 - 1e-9:
            n_beams += 1
            offsets = np.linspace(-config.laser_fov_deg / 2, config.laser_fov_deg / 2, n_beams)
        else:
            offsets = -180.0 + np.arange(n_beams) * (360.0 / n_beams)
        self._offsets = np.deg2rad(offsets)
        for name in _SHARED:
            getattr(self, name).flags.writeable = False
        self._range_cells = config.laser_range_m / res
        self._noise_cells = config.laser_noise_sigma_m / res
        self._zero_noise = np.zeros(n_beams)
        self.belief = np.full(gt.shape, UNKNOWN, dtype=np.uint8)
        self.reachable_free = np.zeros(gt.shape, dtype=bool)
        self.explorable = self.reachable_free
        self._reachable_count = 0
        self._pose: tuple[float, float, float] | None = None
        self.start_pose: tuple[float, float, float] | None = None
        self.start_frame: Frame2D | None = None
        self.path_length_m = 0.0
        self.collisions = 0
        self.steps = 0
        self.start_scan_count = 0
        self.trajectory: list[tuple[float, float, float]] = []
        self._known_free = 0
        self._known_free_reach = 0
        self.last_scan_ranges_m = np.zeros(n_beams)
        self.last_scan_hit = np.zeros(n_beams, dtype=bool)
        self.last_scan_angles = np.zeros(n_beams)

    # ------------------------------------------------------------------ frames and queries
    @property
    def n_beams(self) -> int:
        return int(self._offsets.shape[0])

    @property
    def pad_cells(self) -> int:
        return self._pad

    def map_to_sim(self, x, y):
        """Unpadded map metres -> padded simulator metres (scalars or arrays)."""
        off = self._pad * self.resolution_m
        if np.ndim(x) == 0 and np.ndim(y) == 0:
            return float(x) + off, float(y) + off
        return np.asarray(x, dtype=np.float64) + off, np.asarray(y, dtype=np.float64) + off

    def sim_to_map(self, x, y):
        """Padded simulator metres -> unpadded map metres (scalars or arrays)."""
        off = self._pad * self.resolution_m
        if np.ndim(x) == 0 and np.ndim(y) == 0:
            return float(x) - off, float(y) - off
        return np.asarray(x, dtype=np.float64) - off, np.asarray(y, dtype=np.float64) - off

    def map_to_sim_pose(self, pose) -> tuple[float, float, float]:
        x, y = self.map_to_sim(pose[0], pose[1])
        return x, y, float(pose[2])

    def sim_to_map_pose(self, pose) -> tuple[float, float, float]:
        x, y = self.sim_to_map(pose[0], pose[1])
        return x, y, float(pose[2])

    def is_pose_free(self, x: float, y: float) -> bool:
        """Whether the robot's disc centred at ``(x, y)`` (padded metres) is collision-free (C-space)."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return False
        r, c = world_to_grid(x, y, self.resolution_m)
        h, w = self.gt.shape
        return bool(0 <= r < h and 0 <= c < w and self.cspace_free[r, c])

    @property
    def pose(self) -> tuple[float, float, float]:
        """``(x_m, y_m, theta_rad)`` in the padded grid's metric frame."""
        self._require_reset()
        return self._pose  # type: ignore[return-value]

    @property
    def robot_cell(self) -> tuple[int, int]:
        """``(row, col)`` of the cell containing the robot centre (padded grid)."""
        x, y, _ = self.pose
        return world_to_grid(x, y, self.resolution_m)

    def known_free_cells(self) -> int:
        """Number of FREE cells in the belief map."""
        return self._known_free

    def explored_ratio(self) -> float:
        """Known free cells of ``explorable`` / its size (module docstring)."""
        self._require_reset()
        return self._known_free_reach / self._reachable_count

    @property
    def last_scan(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(angles_rad, measured_ranges_m, hit)`` of the most recent scan (world-frame beam angles)."""
        return self.last_scan_angles, self.last_scan_ranges_m, self.last_scan_hit

    # ------------------------------------------------------------------ episode
    def reset(self, start_pose=None) -> tuple[float, float, float]:
        """Start an episode; returns the start pose in the padded frame (also ``sim.start_pose``).

        Args:
            start_pose: ``(x, y, theta)`` in the *unpadded* map's metric frame, or ``None`` for a random
                collision-free pose drawn from the rng.

        Raises:
            PoseError: the given pose is malformed, outside the map, or puts the robot's disc into an
                obstacle.
        """
        res = self.resolution_m
        if start_pose is None:
            flat = int(self._start_cells[self.rng.integers(self._start_cells.size)])
            r, c = divmod(flat, self.gt.shape[1])
            theta = float(self.rng.uniform(-math.pi, math.pi))
            pose = ((c + 0.5) * res, (r + 0.5) * res, wrap_angle(theta))
        else:
            pose = self._check_start_pose(start_pose)
        self.belief[...] = UNKNOWN
        r, c = world_to_grid(pose[0], pose[1], res)
        self.reachable_free = self._gt_labels == self._gt_labels[r, c]
        self.explorable = self._explorable_cells(r, c)
        self._reachable_count = int(self.explorable.sum())
        self._pose = pose
        self.start_pose = pose
        self.start_frame = Frame2D.from_pose(pose)
        self.path_length_m = 0.0
        self.collisions = 0
        self.steps = 0
        self._known_free = 0
        self._known_free_reach = 0
        self.trajectory = [pose]
        self._scan()
        n_scans = 1
        if self.config.start_rotation_scan:
            step = self.config.angular_step_rad
            n_rot = int(math.ceil(_TWO_PI / step - 1e-9))
            for k in range(1, n_rot + 1):
                turned = min(k * step, _TWO_PI)
                self._pose = (pose[0], pose[1], pose[2] if k == n_rot else wrap_angle(pose[2] + turned))
                self._scan()
                n_scans += 1
        self._pose = pose
        self.start_scan_count = n_scans
        return pose

    def _explorable_cells(self, r: int, c: int) -> np.ndarray:
        """The cells the explored ratio counts for a start in cell ``(r, c)`` (module docstring)."""
        if self.config.explorable == "reachable":
            return self.reachable_free
        cspace = self._cs_labels == self._cs_labels[r, c]
        return cached_observable_cells(self.gt, self.reachable_free, cspace, self.config)

    def check_start_pose(self, start_pose) -> tuple[float, float, float]:
        """The simulator-frame pose of ``start_pose`` (``(x_m, y_m, theta_rad)`` in the map frame), or
        a PoseError saying why :meth:`reset` would refuse it (not numbers, outside the map, inside an
        obstacle, the robot's disc touching one). Needs no reset."""
        return self._check_start_pose(start_pose)

    def _check_start_pose(self, start_pose) -> tuple[float, float, float]:
        try:
            if isinstance(start_pose, (str, bytes)) or any(
                isinstance(v, (str, bytes, bool, np.bool_)) for v in start_pose
            ):  # float("1") and float(True) would pass: a pose is numbers
                raise TypeError
            x, y, theta = (float(v) for v in start_pose)
        except (TypeError, ValueError):
            raise PoseError(
                f"start pose must be three numbers (x_m, y_m, theta_rad), got {start_pose!r}"
            ) from None
        if not all(math.isfinite(v) for v in (x, y, theta)):
            raise PoseError(f"start pose must be finite, got {(x, y, theta)}")
        h, w = (s - 2 * self._pad for s in self.gt.shape)
        res = self.resolution_m
        if not (0.0 <= x < w * res and 0.0 <= y < h * res):
            raise PoseError(
                f"start pose ({x:.3f}, {y:.3f}) m is outside the map (0..{w * res:.3f} x 0..{h * res:.3f} m)"
            )
        sx, sy = self.map_to_sim(x, y)
        r, c = world_to_grid(sx, sy, res)
        if self.gt[r, c]:
            raise PoseError(
                f"start pose ({x:.3f}, {y:.3f}) m is inside an obstacle "
                f"(map cell row {r - self._pad}, col {c - self._pad})"
            )
        if not self.cspace_free[r, c]:
            raise PoseError(
                f"start pose ({x:.3f}, {y:.3f}) m puts the robot's disc (radius "
                f"{self.config.robot_radius_m} m) into an obstacle"
            )
        return sx, sy, wrap_angle(theta)

    def _require_reset(self) -> None:
        if self._pose is None:
            raise PoseError("the simulator has not been reset yet; call sim.reset() first")

    # ------------------------------------------------------------------ primitive commands
    def forward(self) -> StepResult:
        """Move ``linear_step_m`` along the heading (refused on collision), then scan."""
        self._require_reset()
        x, y, th = self._pose  # type: ignore[misc]
        c, s = math.cos(th), math.sin(th)
        inv = 1.0 / self.resolution_m
        step = self.config.linear_step_m
        blocked = _BACKENDS[self.backend][1](self._cobst, x * inv, y * inv, c, s, step * inv)
        if blocked:
            self.collisions += 1
        else:
            self._pose = (x + step * c, y + step * s, th)
            self.path_length_m += step
        return self._finish_step(bool(blocked))

    def rotate(self, direction: int) -> StepResult:
        """Turn by ``direction * angular_step_deg`` (``+1`` towards +y, ``-1`` the other way), then scan."""
        self._require_reset()
        if direction not in (1, -1) or isinstance(direction, bool):
            raise ActionError(f"rotate direction must be +1 or -1, got {direction!r}")
        x, y, th = self._pose  # type: ignore[misc]
        self._pose = (x, y, wrap_angle(th + direction * self.config.angular_step_rad))
        return self._finish_step(False)

    def _finish_step(self, collided: bool) -> StepResult:
        new_free, new_occ = self._scan()
        self.steps += 1
        self.trajectory.append(self._pose)  # type: ignore[arg-type]
        return StepResult(collided, new_free + new_occ, new_free)

    def _scan(self) -> tuple[int, int]:
        x, y, th = self._pose  # type: ignore[misc]
        ang = th + self._offsets
        if self._noise_cells > 0:
            noise = self.rng.normal(0.0, self.config.laser_noise_sigma_m, self._offsets.shape[0])
            noise *= 1.0 / self.resolution_m
        else:
            noise = self._zero_noise
        inv = 1.0 / self.resolution_m
        new_free, new_occ, new_reach = _BACKENDS[self.backend][0](
            self.gt,
            self.belief,
            self.explorable,
            x * inv,
            y * inv,
            np.cos(ang),
            np.sin(ang),
            noise,
            self._range_cells,
            self.last_scan_ranges_m,
            self.last_scan_hit,
        )
        self.last_scan_ranges_m *= self.resolution_m
        self.last_scan_angles = ang
        self._known_free += new_free
        self._known_free_reach += new_reach
        return new_free, new_occ

    # ------------------------------------------------------------------ copies and pickling
    def copy(self) -> Simulator:
        """An independent simulator in the same state (belief, pose, counters, rng state). The per-map
        read-only arrays (ground truth, C-space, labels) are shared, so this is cheap."""
        new = object.__new__(Simulator)
        new.__dict__.update(self.__dict__)
        new.belief = self.belief.copy()
        new.trajectory = list(self.trajectory)
        new.rng = _copy.deepcopy(self.rng)
        new.last_scan_ranges_m = self.last_scan_ranges_m.copy()
        new.last_scan_hit = self.last_scan_hit.copy()
        return new

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        for name in _SHARED:
            arr = getattr(self, name)
            if arr.flags.writeable:
                arr.flags.writeable = False

    def __repr__(self) -> str:
        h, w = self.gt.shape
        where = (
            "not reset"
            if self._pose is None
            else f"pose=({self._pose[0]:.2f}, {self._pose[1]:.2f}, "
            f"{self._pose[2]:.2f}), explored={self.explored_ratio():.3f}"
        )
        return f"Simulator({self.map_name!r}, {h}x{w} padded cells, {where})"
