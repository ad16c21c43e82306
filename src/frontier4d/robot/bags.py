"""ROS 1 and ROS 2 bags through ``rosbags`` (pure Python, no ROS install): the map updates of a recorded
run with the robot's pose before each, and writing such bags from the simulator (for tests and demos).

Poses come from a ``geometry_msgs/PoseStamped``, ``geometry_msgs/PoseWithCovarianceStamped`` or
``nav_msgs/Odometry`` topic, or, without one, from ``/tf`` and ``/tf_static``: ``map -> odom -> base_link``
(any chain from the global frame to the robot's frame) composed in the plane (yaw only, REP 105).
Every problem with a bag (missing, corrupt, no such topic, a topic of another message type) is one
:class:`~frontier4d.errors.MapError` naming the bag and the problem.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from frontier4d.errors import MapError
from frontier4d.grid import wrap_angle
from frontier4d.robot.messages import grid_from_msg, quaternion_yaw

OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
POSE_TYPES = (
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "nav_msgs/msg/Odometry",
)
TF_TYPE = "tf2_msgs/msg/TFMessage"
TF_TOPICS = ("/tf", "/tf_static")


@dataclass(frozen=True)
class MapUpdate:
    """One map message of a bag: ``stamp_s`` (its header stamp, seconds), the grid, ``resolution_m``,
    ``origin`` ``(x, y, yaw)``, and the latest robot ``pose`` ``(x, y, yaw)`` received before it in bag
    order (None when there was none yet). A message that is no usable OccupancyGrid (its data does not
    hold width x height cells, say) has ``grid`` None and the problem in ``error``."""

    stamp_s: float
    grid: np.ndarray | None
    resolution_m: float
    origin: tuple[float, float, float]
    pose: tuple[float, float, float] | None
    error: str = ""


def _stamp(header: Any) -> float:
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


def _pose2d(p: Any) -> tuple[float, float, float]:
    q = p.orientation
    return float(p.position.x), float(p.position.y), quaternion_yaw(q.x, q.y, q.z, q.w)


def _compose(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    """Pose ``b`` given in frame ``a`` -> the frame ``a`` is given in."""
    c, s = math.cos(a[2]), math.sin(a[2])
    yaw = wrap_angle(a[2] + b[2])
    return a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], yaw


class TfTree:
    """The latest planar transform of every ``parent -> child`` edge seen on ``/tf`` / ``/tf_static``."""

    def __init__(self) -> None:
        self._parent: dict[str, tuple[str, tuple[float, float, float]]] = {}

    def add(self, msg: Any) -> None:
        for t in msg.transforms:
            tr, q = t.transform.translation, t.transform.rotation
            child = t.child_frame_id.lstrip("/")
            self._parent[child] = (
                t.header.frame_id.lstrip("/"),
                (float(tr.x), float(tr.y), quaternion_yaw(q.x, q.y, q.z, q.w)),
            )

    def lookup(self, target: str, source: str) -> tuple[float, float, float] | None:
        """The pose of frame ``source`` in frame ``target`` (None when the chain is not known yet)."""
        chain = []
        frame = source
        for _ in range(64):
            if frame == target:
                pose = (0.0, 0.0, 0.0)
                for step in reversed(chain):
                    pose = _compose(pose, step)
                return pose
            if frame not in self._parent:
                return None
            frame, step = self._parent[frame]
            chain.append(step)
        return None


def _open(path: Path):
    # rosbags is an optional dependency (the `ros` extra): imported only when a bag is read or written
    from rosbags.highlevel import AnyReader

    if not path.exists():
        raise MapError(f"{path}: bag not found")
    try:
        reader = AnyReader([path])
        reader.open()
    except Exception as exc:  # rosbags raises its own reader errors (and OSError / KeyError) for bad files
        raise MapError(f"{path}: not a readable ROS 1 or ROS 2 bag ({type(exc).__name__}: {exc})") from None
    return reader


def _topic_type(reader: Any, path: Path, topic: str, allowed: Sequence[str], flag: str) -> str:
    topics = reader.topics
    if topic not in topics:
        have = ", ".join(f"{t} ({i.msgtype})" for t, i in sorted(topics.items())) or "none"
        raise MapError(f"{path}: the bag has no topic {topic} ({flag}); its topics: {have}")
    msgtype = topics[topic].msgtype
    if msgtype not in allowed:
        raise MapError(f"{path}: topic {topic} holds {msgtype}, not {' or '.join(allowed)} ({flag})")
    return msgtype


def read_map_updates(
    path: str | Path,
    map_topic: str = "/map",
    pose_topic: str | None = None,
    global_frame: str = "map",
    robot_frame: str = "base_link",
) -> Iterator[MapUpdate]:
    """The :class:`MapUpdate` of every ``map_topic`` message of the bag at ``path``, in bag order, each with
    the latest pose before it from ``pose_topic``, or, when None, from ``/tf`` (``global_frame`` ->
    ``robot_frame``)."""
    path = Path(path)
    reader = _open(path)
    try:
        _topic_type(reader, path, map_topic, (OCCUPANCY_GRID,), "--map-topic")
        if pose_topic is not None:
            _topic_type(reader, path, pose_topic, POSE_TYPES, "--pose-topic")
            pose_topics = {pose_topic}
        else:
            pose_topics = {t for t in TF_TOPICS if t in reader.topics}
            if not pose_topics:
                raise MapError(f"{path}: no --pose-topic given and the bag has no /tf to read the pose from")
            for t in pose_topics:
                _topic_type(reader, path, t, (TF_TYPE,), "tf")
        wanted = {map_topic} | pose_topics
        conns = [c for c in reader.connections if c.topic in wanted]
        tf = TfTree()
        pose = None
        for conn, _, raw in reader.messages(connections=conns):
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as exc:  # a damaged message: said, with its topic
                raise MapError(
                    f"{path}: cannot decode a {conn.msgtype} message on {conn.topic} ({exc})"
                ) from None
            if conn.topic == map_topic:
                try:
                    grid, res, origin = grid_from_msg(msg)
                except MapError as exc:  # one bad map: said in its row, the next one is read
                    yield MapUpdate(_stamp(msg.header), None, math.nan, (math.nan,) * 3, pose, str(exc))
                    continue
                yield MapUpdate(_stamp(msg.header), grid, res, origin, pose)
            elif pose_topic is not None:
                inner = msg.pose.pose if conn.msgtype != POSE_TYPES[0] else msg.pose
                pose = _pose2d(inner)
            else:
                tf.add(msg)
                pose = tf.lookup(global_frame, robot_frame) or pose
    finally:
        reader.close()


def _typestore(ros: int):
    from rosbags.typesys import Stores, get_typestore  # optional dependency, as in _open

    if ros not in (1, 2):
        raise MapError(f"a bag is ROS 1 or ROS 2, got {ros!r}")
    ts = get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)
    if TF_TYPE not in ts.types:  # rosbags' ROS 1 store has no tf2_msgs: its one-line definition
        from rosbags.typesys import get_types_from_msg  # optional dependency, as in _open

        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF_TYPE))
    return ts


def write_bag(
    path: str | Path,
    updates: Sequence[Any],
    *,
    ros: int = 1,
    pose: str = "tf",
    period_s: float = 1.0,
    map_topic: str = "/map",
    pose_topic: str = "/pose",
) -> Path:
    """Write a bag of ``updates`` (objects with ``grid``, ``resolution_m``, ``origin`` and ``pose``, e.g.
    :class:`~frontier4d.robot.simmap.RobotMap`), one every ``period_s``: each pose first, then the map.
    ``pose``: ``"tf"`` (``map -> odom`` identity plus ``odom -> base_link`` on ``/tf``), ``"pose"``
    (PoseStamped on ``pose_topic``) or ``"odom"`` (Odometry on ``pose_topic``). ``ros`` 1 writes a
    ``.bag`` file, 2 a rosbag2 folder (sqlite3)."""
    # rosbags is an optional dependency (the `ros` extra): imported only when a bag is written
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import Writer as Writer2

    path = Path(path)
    ts = _typestore(ros)
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]
    head = T["std_msgs/msg/Header"]

    def header(t: float, frame: str):
        stamp = Time(sec=int(t), nanosec=int(round((t - int(t)) * 1e9)))
        if ros == 1:
            return head(seq=0, stamp=stamp, frame_id=frame)
        return head(stamp=stamp, frame_id=frame)

    def quat(yaw: float):
        return T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def pose_msg(x: float, y: float, yaw: float):
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=quat(yaw)
        )

    def transform(t: float, parent: str, child: str, x: float, y: float, yaw: float):
        tr = T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.0), rotation=quat(yaw)
        )
        return T["geometry_msgs/msg/TransformStamped"](
            header=header(t, parent), child_frame_id=child, transform=tr
        )

    def ser(msg: Any, msgtype: str) -> bytes:
        return ts.serialize_ros1(msg, msgtype) if ros == 1 else ts.serialize_cdr(msg, msgtype)

    if pose not in ("tf", "pose", "odom"):
        raise MapError(f"pose must be 'tf', 'pose' or 'odom', got {pose!r}")
    writer = Writer1(path) if ros == 1 else Writer2(path, version=9)
    with writer:
        conn_map = writer.add_connection(map_topic, OCCUPANCY_GRID, typestore=ts)
        ptype = {"tf": TF_TYPE, "pose": POSE_TYPES[0], "odom": POSE_TYPES[2]}[pose]
        conn_pose = writer.add_connection("/tf" if pose == "tf" else pose_topic, ptype, typestore=ts)
        for i, u in enumerate(updates):
            t = 1.0 + i * period_s
            ns = int(round(t * 1e9))
            x, y, yaw = u.pose
            if pose == "tf":
                msg = T[TF_TYPE](
                    transforms=[
                        transform(t, "map", "odom", 0.0, 0.0, 0.0),
                        transform(t, "odom", "base_link", x, y, yaw),
                    ]
                )
            elif pose == "pose":
                msg = T[ptype](header=header(t, "map"), pose=pose_msg(x, y, yaw))
            else:
                cov = np.zeros(36, dtype=np.float64)
                twist = T["geometry_msgs/msg/Twist"](
                    linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                    angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                )
                msg = T[ptype](
                    header=header(t, "map"),
                    child_frame_id="base_link",
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose_msg(x, y, yaw), covariance=cov),
                    twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov),
                )
            writer.write(conn_pose, ns, ser(msg, ptype))
            grid = np.asarray(u.grid, dtype=np.int8)
            info = T["nav_msgs/msg/MapMetaData"](
                map_load_time=Time(sec=int(t), nanosec=0),
                resolution=float(u.resolution_m),
                width=grid.shape[1],
                height=grid.shape[0],
                origin=pose_msg(float(u.origin[0]), float(u.origin[1]), float(u.origin[2])),
            )
            m = T[OCCUPANCY_GRID](header=header(t, "map"), info=info, data=grid.reshape(-1))
            writer.write(conn_map, ns + 1, ser(m, OCCUPANCY_GRID))
    return path
