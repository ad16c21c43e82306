"""The ROS nodes' shared message conversion on real message types, without a ROS install: rosbags' ROS 2
(Humble) and ROS 1 (Noetic) types, through their wire formats (CDR, ROS 1 serialisation); genpy's own
ROS 1 classes too when rospy is installed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from frontier4d.errors import MapError, PoseError
from frontier4d.robot.ros.convert import (
    fill_occupancy_grid,
    fill_pose,
    map_from_msg,
    message_type,
    pose_from_msg,
    yaw_quaternion,
)

typesys = pytest.importorskip("rosbags.typesys")


@pytest.fixture(scope="module", params=["ros2", "ros1"])
def store(request):
    """(typestore, serialize, deserialize, type prefix) for ROS 2 Humble (CDR) and ROS 1 Noetic."""
    if request.param == "ros2":
        ts = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
        return ts, ts.serialize_cdr, ts.deserialize_cdr, "msg/"
    ts = typesys.get_typestore(typesys.Stores.ROS1_NOETIC)
    return ts, ts.serialize_ros1, ts.deserialize_ros1, "msg/"


def _types(ts):
    return ts.types


def _time(ts):
    return _types(ts)["builtin_interfaces/msg/Time"](sec=0, nanosec=0)


def _header(ts, frame="map"):
    t = _types(ts)
    fields = t["std_msgs/msg/Header"].__dataclass_fields__
    if "seq" in fields:  # ROS 1
        return t["std_msgs/msg/Header"](seq=0, stamp=_time(ts), frame_id=frame)
    return t["std_msgs/msg/Header"](stamp=_time(ts), frame_id=frame)


def _pose(ts):
    t = _types(ts)
    return t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
    )


def _empty_grid_msg(ts):
    t = _types(ts)
    info = t["nav_msgs/msg/MapMetaData"](
        map_load_time=_time(ts), resolution=1.0, width=0, height=0, origin=_pose(ts)
    )
    return t["nav_msgs/msg/OccupancyGrid"](header=_header(ts), info=info, data=np.zeros(0, dtype=np.int8))


def _sample_grid() -> np.ndarray:
    rng = np.random.default_rng(3)
    g = rng.choice(np.array([-1, 0, 100, 50], dtype=np.int8), size=(7, 11))
    g[0, 0], g[0, 1], g[1, 0] = 100, 0, -1  # row 0 is the lowest y: data[0], data[1], data[11]
    return g


def test_grid_round_trip_through_the_wire_format(store):
    ts, ser, de, _ = store
    g = _sample_grid()
    msg = fill_occupancy_grid(_empty_grid_msg(ts), g, 0.05, (-3.5, 2.25, 0.3))
    back = de(ser(msg, "nav_msgs/msg/OccupancyGrid"), "nav_msgs/msg/OccupancyGrid")
    assert back.info.width == 11 and back.info.height == 7
    assert list(back.data[:2]) == [100, 0] and back.data[11] == -1  # row-major from the origin
    grid, res, origin = map_from_msg(back)
    assert grid.dtype == np.int8 and grid.shape == (7, 11)
    np.testing.assert_array_equal(grid, g)
    assert res == pytest.approx(0.05)
    assert origin == pytest.approx((-3.5, 2.25, 0.3))


def test_message_type_names(store):
    ts = store[0]
    assert message_type(_empty_grid_msg(ts)) == "nav_msgs/OccupancyGrid"
    t = _types(ts)["geometry_msgs/msg/PoseStamped"](header=_header(ts), pose=_pose(ts))
    assert message_type(t) == "geometry_msgs/PoseStamped"


def test_pose_stamped_round_trip(store):
    ts, ser, de, _ = store
    t = _types(ts)
    for yaw in (0.0, 1.0, -2.5, math.pi - 1e-9):
        msg = fill_pose(
            t["geometry_msgs/msg/PoseStamped"](header=_header(ts), pose=_pose(ts)), 1.5, -2.0, yaw
        )
        back = de(ser(msg, "geometry_msgs/msg/PoseStamped"), "geometry_msgs/msg/PoseStamped")
        x, y, got = pose_from_msg(back)
        assert (x, y) == pytest.approx((1.5, -2.0))
        assert math.isclose(math.remainder(got - yaw, 2 * math.pi), 0.0, abs_tol=1e-9)


def test_transform_and_odometry_poses(store):
    ts = store[0]
    t = _types(ts)
    tf = t["geometry_msgs/msg/TransformStamped"](
        header=_header(ts),
        child_frame_id="base_link",
        transform=t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](x=2.0, y=3.0, z=0.5),
            rotation=t["geometry_msgs/msg/Quaternion"](*yaw_quaternion(0.75)),
        ),
    )
    assert pose_from_msg(tf) == pytest.approx((2.0, 3.0, 0.75))
    cov = t["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(ts), covariance=np.zeros(36))
    twist = t["geometry_msgs/msg/TwistWithCovariance"](
        twist=t["geometry_msgs/msg/Twist"](
            linear=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            angular=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
        ),
        covariance=np.zeros(36),
    )
    odom = t["nav_msgs/msg/Odometry"](
        header=_header(ts, "odom"), child_frame_id="base_link", pose=cov, twist=twist
    )
    fill_pose(odom, -1.0, 0.5, -1.25)
    assert pose_from_msg(odom) == pytest.approx((-1.0, 0.5, -1.25))
    with pytest.raises(PoseError, match="holds no pose"):
        pose_from_msg(_header(ts))


def test_bad_maps_are_one_map_error(store):
    ts = store[0]
    g = _sample_grid()
    msg = fill_occupancy_grid(_empty_grid_msg(ts), g, 0.05, (0.0, 0.0, 0.0))
    msg.data = msg.data[:-3]
    with pytest.raises(MapError, match=r"11 x 7 = 77 cells, data has 74"):
        map_from_msg(msg)
    wrong = _types(ts)["geometry_msgs/msg/PoseStamped"](header=_header(ts), pose=_pose(ts))
    with pytest.raises(
        MapError, match="expected a nav_msgs/OccupancyGrid message .* got geometry_msgs/PoseStamped"
    ):
        map_from_msg(wrong)
    msg = fill_occupancy_grid(_empty_grid_msg(ts), g, float("nan"), (0.0, 0.0, 0.0))
    with pytest.raises(MapError, match="resolution"):
        map_from_msg(msg)
    msg = fill_occupancy_grid(_empty_grid_msg(ts), g, 0.05, (0.0, 0.0, 0.0))
    msg.data = msg.data.copy()
    msg.data[5] = 101
    with pytest.raises(MapError, match="-1 .* 0..100; 1 cells"):
        map_from_msg(msg)
    msg.data[5] = 0
    q = msg.info.origin.orientation
    q.x, q.w = math.sin(0.2), math.cos(0.2)  # roll
    with pytest.raises(MapError, match="roll or pitch"):
        map_from_msg(msg)


def test_fill_data_kinds():
    ts = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
    g = _sample_grid()
    for kind in ("array", "list", "bytes"):
        msg = fill_occupancy_grid(_empty_grid_msg(ts), g, 0.1, (0.0, 0.0, 0.0), data_as=kind)
        np.testing.assert_array_equal(map_from_msg(msg)[0], g)
    with pytest.raises(ValueError, match="data_as"):
        fill_occupancy_grid(_empty_grid_msg(ts), g, 0.1, (0.0, 0.0, 0.0), data_as="tuple")
    with pytest.raises(MapError, match="2-D"):
        fill_occupancy_grid(_empty_grid_msg(ts), g.ravel(), 0.1, (0.0, 0.0, 0.0))


def test_genpy_ros1_messages():
    """rospy's own classes (plain and numpy_msg) through their serialisation."""
    from io import BytesIO

    from frontier4d.robot.ros import import_rospy

    try:
        import_rospy()
        from nav_msgs.msg import OccupancyGrid
        from rospy.numpy_msg import numpy_msg
    except ImportError as exc:
        pytest.skip(f"rospy is not installed: {exc}")
    g = _sample_grid()
    msg = fill_occupancy_grid(OccupancyGrid(), g, 0.05, (1.0, -2.0, -0.5), data_as="list")
    buf = BytesIO()
    msg.serialize(buf)
    for cls in (OccupancyGrid, numpy_msg(OccupancyGrid)):
        back = cls()
        back.deserialize(buf.getvalue())
        assert message_type(back) == "nav_msgs/OccupancyGrid"
        grid, res, origin = map_from_msg(back)
        np.testing.assert_array_equal(grid, g)
        assert (res, *origin) == pytest.approx((0.05, 1.0, -2.0, -0.5))
