"""The robot-start frame (paper Fig. 1b): a 2-D homogeneous transform of the world (grid metric) frame.

The start frame has its origin at the robot's start position and its +x axis along the start heading;
+y is +x turned by +90 degrees in the world's own handedness (world x along columns, y along rows, see
:mod:`frontier4d.grid`). With start pose ``(x0, y0, theta0)`` the start-to-world matrix is::

    T = [[cos theta0, -sin theta0, x0],
         [sin theta0,  cos theta0, y0],
         [0,           0,          1 ]]

so ``p_world = T @ [p_start, 1]`` and ``p_start = T^-1 @ [p_world, 1]``. The paper expresses the global
map (the 4D point cloud) in this frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from frontier4d.errors import PoseError
from frontier4d.grid import wrap_angle


def _as_points(xy) -> tuple[np.ndarray, bool]:
    a = np.asarray(xy, dtype=np.float64)
    if a.ndim == 1 and a.shape[0] == 2:
        return a[None, :], True
    if a.ndim == 2 and a.shape[1] == 2:
        return a, False
    raise PoseError(f"points must be an (N, 2) array or a single (x, y) point, got shape {a.shape}")


@dataclass(frozen=True)
class Frame2D:
    """A rigid 2-D frame given by its pose ``(x0, y0, theta0)`` in the world frame.

    ``matrix`` is the 3x3 start-to-world homogeneous transform ``T``; ``inverse`` is ``T^-1``.
    """

    x0: float
    y0: float
    theta0: float
    matrix: np.ndarray = field(init=False, repr=False, compare=False)
    inverse: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        c, s = math.cos(self.theta0), math.sin(self.theta0)
        m = np.array([[c, -s, self.x0], [s, c, self.y0], [0.0, 0.0, 1.0]])
        inv = np.array(
            [[c, s, -(c * self.x0 + s * self.y0)], [-s, c, s * self.x0 - c * self.y0], [0.0, 0.0, 1.0]]
        )
        m.flags.writeable = False
        inv.flags.writeable = False
        object.__setattr__(self, "matrix", m)
        object.__setattr__(self, "inverse", inv)

    @classmethod
    def from_pose(cls, pose) -> Frame2D:
        """The frame whose origin and +x axis are the pose ``(x, y, theta)``."""
        x, y, th = (float(v) for v in pose)
        return cls(x, y, th)

    def world_to_start(self, xy) -> np.ndarray:
        """World points (``(N, 2)`` or one ``(x, y)``) -> start-frame points, same shape."""
        p, single = _as_points(xy)
        out = p @ self.inverse[:2, :2].T + self.inverse[:2, 2]
        return out[0] if single else out

    def start_to_world(self, xy) -> np.ndarray:
        """Start-frame points (``(N, 2)`` or one ``(x, y)``) -> world points, same shape."""
        p, single = _as_points(xy)
        out = p @ self.matrix[:2, :2].T + self.matrix[:2, 2]
        return out[0] if single else out

    def grid_to_start(self, rows, cols, resolution_m: float) -> np.ndarray:
        """Cell centres ``(rows[i], cols[i])`` of the world grid -> ``(N, 2)`` start-frame points (metres)."""
        r = np.atleast_1d(np.asarray(rows, dtype=np.float64))
        c = np.atleast_1d(np.asarray(cols, dtype=np.float64))
        if r.shape != c.shape or r.ndim != 1:
            raise PoseError(f"rows and cols must be 1-D and the same length, got {r.shape} and {c.shape}")
        xy = np.stack([(c + 0.5) * resolution_m, (r + 0.5) * resolution_m], axis=1)
        return self.world_to_start(xy)

    def heading_to_start(self, theta: float) -> float:
        """A world heading -> the start frame, wrapped to ``[-pi, pi)``."""
        return wrap_angle(theta - self.theta0)
