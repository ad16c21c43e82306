"""OccupancyGrid arrays in the map frame, shared by the robot side (:mod:`frontier4d.robot`) and its pictures
(:mod:`frontier4d.viz.robot`), so that neither imports the other: where a grid lies in the map frame
(:class:`GridGeometry`, REP 103: metres, radians, y up) and its free / occupied classes (:func:`classify`).

An OccupancyGrid is ``int8 [H, W]``, row-major from its origin, row 0 at the lowest y: ``-1`` unknown,
``0..100`` occupancy. Cell ``(r, c)`` covers the grid-frame square ``[c * res, (c + 1) * res) x [r * res,
(r + 1) * res)``; the grid frame is the map frame moved to the ``origin`` pose ``(x, y, yaw)``, the outer
corner of cell (0, 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from frontier4d.errors import PoseError
from frontier4d.grid import wrap_angle


def classify(grid: np.ndarray, free_thresh: int, occupied_thresh: int) -> tuple[np.ndarray, np.ndarray]:
    """``(occupied, free)``: two ``bool [H, W]`` masks of an OccupancyGrid array (-1 is neither)."""
    occupied = grid >= occupied_thresh
    free = (grid >= 0) & (grid <= free_thresh)
    return occupied, free


@dataclass(frozen=True)
class GridGeometry:
    """Where a grid lies in the map frame: ``resolution_m`` metres per cell, ``origin`` the map-frame pose
    ``(x, y, yaw)`` of cell (0, 0)'s outer corner, ``shape`` ``(H, W)``."""

    resolution_m: float
    origin: tuple[float, float, float]
    shape: tuple[int, int]

    def map_to_grid(self, xy: np.ndarray) -> np.ndarray:
        """Map-frame points ``(N, 2)`` -> grid-frame metres ``(N, 2)`` (x along columns, y along rows)."""
        ox, oy, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        d = np.asarray(xy, dtype=np.float64).reshape(-1, 2) - (ox, oy)
        return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)

    def grid_to_map(self, xy: np.ndarray) -> np.ndarray:
        """Grid-frame metres ``(N, 2)`` -> map-frame points ``(N, 2)``."""
        ox, oy, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return np.stack([ox + c * p[:, 0] - s * p[:, 1], oy + s * p[:, 0] + c * p[:, 1]], axis=1)

    def yaw_to_grid(self, yaw: float) -> float:
        return wrap_angle(yaw - self.origin[2])

    def yaw_to_map(self, yaw: float) -> float:
        return wrap_angle(yaw + self.origin[2])

    def extent_m(self) -> tuple[float, float]:
        """Width and height of the grid in metres."""
        return self.shape[1] * self.resolution_m, self.shape[0] * self.resolution_m

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """The ``(row, col)`` of the map-frame point (may lie outside the grid)."""
        gx, gy = self.map_to_grid(np.array([[x, y]]))[0]
        return int(math.floor(gy / self.resolution_m)), int(math.floor(gx / self.resolution_m))

    def check_pose(
        self, pose: tuple[float, float, float], grid: np.ndarray, occupied_thresh: int
    ) -> tuple[int, int]:
        """The robot's cell; PoseError when the pose lies outside the grid or on an occupied cell."""
        x, y, _ = pose
        r, c = self.cell_of(x, y)
        h, w = self.shape
        if not (0 <= r < h and 0 <= c < w):
            corners = self.grid_to_map(np.array([[0.0, 0.0], [w * self.resolution_m, h * self.resolution_m]]))
            raise PoseError(
                f"robot pose ({x:g}, {y:g}) is outside the map (cells {w} x {h} of {self.resolution_m:g} m "
                f"from ({corners[0, 0]:g}, {corners[0, 1]:g}) to ({corners[1, 0]:g}, {corners[1, 1]:g}))"
            )
        if grid[r, c] >= occupied_thresh:
            raise PoseError(
                f"robot pose ({x:g}, {y:g}) is inside an obstacle (cell row {r}, col {c} is occupied)"
            )
        return r, c
