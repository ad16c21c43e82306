"""``nav_msgs/OccupancyGrid``-like messages (ROS 1, ROS 2 or rosbags, duck-typed) -> numpy grids."""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np

from frontier4d.errors import MapError


class OccupancyGridMsgLike(Protocol):
    """What :meth:`Explorer.from_msg` reads of a ``nav_msgs/OccupancyGrid`` (ROS 1, ROS 2 or rosbags):
    ``info.width``, ``info.height``, ``info.resolution``, ``info.origin.position.{x, y}``,
    ``info.origin.orientation.{x, y, z, w}`` and ``data`` (``width * height`` int8 values)."""

    info: Any
    data: Any


def quaternion_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rotation about +z, radians) of a unit quaternion."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def grid_from_msg(msg: Any) -> tuple[np.ndarray, float, tuple[float, float, float]]:
    """``(grid int8 [H, W], resolution_m, origin (x, y, yaw))`` of an OccupancyGrid-like message; a
    MapError when a field is missing or the data does not hold ``width * height`` cells."""
    try:
        info = msg.info
        width, height = int(info.width), int(info.height)
        res = float(info.resolution)
        pos, q = info.origin.position, info.origin.orientation
        origin = (float(pos.x), float(pos.y), quaternion_yaw(float(q.x), float(q.y), float(q.z), float(q.w)))
        data = msg.data
    except (AttributeError, TypeError, ValueError) as exc:
        raise MapError(
            f"not an OccupancyGrid message ({type(msg).__name__}: {exc}); expected info.width, info.height, "
            "info.resolution, info.origin and data"
        ) from None
    arr = np.asarray(data)
    if arr.dtype.kind not in "iu":
        try:
            arr = np.asarray(data, dtype=np.int16)
        except (TypeError, ValueError):
            raise MapError(f"OccupancyGrid data must be integers, got {arr.dtype}") from None
    arr = arr.reshape(-1)
    if width < 1 or height < 1 or arr.size != width * height:
        raise MapError(
            f"OccupancyGrid size does not match its metadata: info.width x info.height = {width} x {height} "
            f"= {width * height} cells, data has {arr.size}"
        )
    return arr.astype(np.int8, copy=False).reshape(height, width), res, origin
