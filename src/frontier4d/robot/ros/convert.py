"""Message conversion shared by the ROS 1 and ROS 2 nodes (no ROS import: duck-typed on the fields).

Works on ``rospy``/genpy messages (ROS 1), ``rclpy`` messages (ROS 2) and rosbags' message dataclasses
(both): all of them expose ``nav_msgs/OccupancyGrid`` as ``info.{width, height, resolution, origin}`` and
``data``, and poses as ``position.{x, y, z}`` / ``orientation.{x, y, z, w}``. Frames follow REP 103 / 105:
metres and radians, yaw about +z, the map frame's grid row 0 at the lowest y.

* :func:`map_from_msg`: an OccupancyGrid (checked to be one) -> ``(grid int8 [H, W], resolution_m,
  origin (x, y, yaw))``, what :meth:`frontier4d.robot.Explorer.update` takes.
* :func:`fill_occupancy_grid`: the other way, into a message object the caller made.
* :func:`pose_from_msg` / :func:`fill_pose`: ``(x, y, yaw)`` from and into a Pose, PoseStamped,
  Transform or TransformStamped.
* :func:`message_type`: the ``package/Name`` of any of those message kinds (ROS 2's ``msg/`` dropped).
"""

from __future__ import annotations

import array
import math
from typing import Any

import numpy as np

from frontier4d.errors import MapError, PoseError
from frontier4d.robot.messages import grid_from_msg, quaternion_yaw

OCCUPANCY_GRID = "nav_msgs/OccupancyGrid"


def message_type(msg: Any) -> str:
    """``"package/Name"`` of a ROS 1 (``_type``), rosbags (``__msgtype__``) or rclpy message (its class's
    module ``package.msg._name``); ``"package/msg/Name"`` is shortened to ``"package/Name"``; the class
    name when none of these is there."""
    name = getattr(msg, "_type", None) or getattr(msg, "__msgtype__", None)
    if not isinstance(name, str):
        cls = type(msg)
        pkg = cls.__module__.split(".")[0]
        name = f"{pkg}/{cls.__name__}" if ".msg" in cls.__module__ else cls.__name__
    parts = name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        name = f"{parts[0]}/{parts[2]}"
    return name


def map_from_msg(msg: Any) -> tuple[np.ndarray, float, tuple[float, float, float]]:
    """``(grid int8 [H, W], resolution_m, origin (x, y, yaw))`` of a ``nav_msgs/OccupancyGrid``.

    Raises:
        MapError: a message of another type, a missing field, data whose length is not
            ``info.width * info.height``, values outside -1..100, a resolution that is not a finite
            number > 0, or an origin with roll or pitch (a map must lie in the map frame's x-y plane).
    """
    kind = message_type(msg)
    if kind != OCCUPANCY_GRID and kind.split("/")[-1] != "OccupancyGrid":
        raise MapError(f"expected a {OCCUPANCY_GRID} message on the map topic, got {kind}")
    grid, res, origin = grid_from_msg(msg)
    if not (math.isfinite(res) and res > 0):
        raise MapError(f"OccupancyGrid info.resolution must be a finite number of metres > 0, got {res!r}")
    bad = (grid < -1) | (grid > 100)
    if bad.any():
        raise MapError(f"OccupancyGrid data must be -1 (unknown) or 0..100; {int(bad.sum())} cells are not")
    q = msg.info.origin.orientation
    qx, qy, qz, qw = (float(v) for v in (q.x, q.y, q.z, q.w))
    if not all(math.isfinite(v) for v in (qx, qy, qz, qw, *origin)):
        raise MapError("OccupancyGrid info.origin must be finite numbers")
    if abs(qx) > 1e-6 or abs(qy) > 1e-6:
        raise MapError(
            f"OccupancyGrid info.origin has roll or pitch (quaternion x={qx:g}, y={qy:g}); expected 0"
        )
    return grid, res, origin


def yaw_quaternion(yaw_rad: float) -> tuple[float, float, float, float]:
    """The unit quaternion ``(x, y, z, w)`` of a rotation by ``yaw_rad`` about +z."""
    half = 0.5 * float(yaw_rad)
    return 0.0, 0.0, math.sin(half), math.cos(half)


def _position_orientation(msg: Any) -> tuple[Any, Any]:
    inner = msg
    for _ in range(3):  # PoseStamped.pose, TransformStamped.transform, Odometry.pose.pose
        if hasattr(inner, "position"):
            return inner.position, inner.orientation
        if hasattr(inner, "translation"):
            return inner.translation, inner.rotation
        inner = getattr(inner, "transform", None) or getattr(inner, "pose", None)
        if inner is None:
            break
    raise PoseError(f"{message_type(msg)} holds no pose (position/orientation or translation/rotation)")


def pose_from_msg(msg: Any) -> tuple[float, float, float]:
    """``(x_m, y_m, yaw_rad)`` of a Pose, PoseStamped, Transform, TransformStamped, PoseWithCovariance or
    Odometry (z, roll and pitch ignored); a PoseError when a value is not finite."""
    p, q = _position_orientation(msg)
    x, y = float(p.x), float(p.y)
    yaw = quaternion_yaw(float(q.x), float(q.y), float(q.z), float(q.w))
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        raise PoseError(f"pose ({x}, {y}, yaw {yaw}) is not finite")
    return x, y, yaw


def fill_pose(msg: Any, x_m: float, y_m: float, yaw_rad: float) -> Any:
    """Write ``(x_m, y_m, yaw_rad)`` (z = 0) into the pose part of ``msg`` (as :func:`pose_from_msg`
    reads it); returns ``msg``."""
    p, q = _position_orientation(msg)
    p.x, p.y, p.z = float(x_m), float(y_m), 0.0
    q.x, q.y, q.z, q.w = yaw_quaternion(yaw_rad)
    return msg


def fill_occupancy_grid(
    msg: Any,
    grid: np.ndarray,
    resolution_m: float,
    origin: tuple[float, float, float],
    *,
    data_as: str = "array",
) -> Any:
    """Write ``grid`` (``int8 [H, W]``, row 0 at the lowest y), its resolution and origin ``(x, y, yaw)``
    into ``msg.info`` and ``msg.data`` of an OccupancyGrid the caller made (the header is the caller's).

    Args:
        data_as: ``"array"`` (an ``int8`` numpy array: rosbags, or a ROS 1 ``numpy_msg``), ``"list"``
            (a list of ints: plain genpy) or ``"bytes"`` (``array.array('b')``: rclpy).
    """
    g = np.ascontiguousarray(grid, dtype=np.int8)
    if g.ndim != 2:
        raise MapError(f"grid must be 2-D, got shape {g.shape}")
    info = msg.info
    info.height, info.width = int(g.shape[0]), int(g.shape[1])
    info.resolution = float(resolution_m)
    fill_pose(info.origin, *origin)
    flat = g.reshape(-1)
    if data_as == "array":
        msg.data = flat.copy()
    elif data_as == "list":
        msg.data = flat.tolist()
    elif data_as == "bytes":
        msg.data = array.array("b", flat.tobytes())
    else:
        raise ValueError(f"data_as must be 'array', 'list' or 'bytes', got {data_as!r}")
    return msg
