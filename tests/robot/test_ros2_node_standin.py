"""The ROS 2 node's own code (frontier4d.robot.ros.ros2) run against small stand-ins for rclpy, tf2_ros
and nav2_msgs, with rosbags' ROS 2 message classes as the messages: rclpy does not install here, so this
is the closest to running it. The stand-ins copy the rclpy calls the node makes (declare_parameter /
get_parameter, create_publisher / subscription / service / timer, ActionClient.server_is_ready /
send_goal_async, goal handles' accepted / get_result_async / cancel_goal_async, tf2_ros.Buffer
.lookup_transform); they check the adapter's logic and wiring, not rclpy itself."""

from __future__ import annotations

import dataclasses
import json
import sys
import types

import numpy as np
import pytest

from frontier4d.robot.ros.convert import fill_occupancy_grid, fill_pose, pose_from_msg
from frontier4d.robot.ros.sim_robot import SimRobot

typesys = pytest.importorskip("rosbags.typesys")
T = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE).types
_SCALARS = {"float": 0.0, "int": 0, "str": "", "bool": False}


def new(type_name: str):
    """A rosbags ROS 2 message with every field zero / empty."""

    def build(cls):
        kw = {}
        for f in dataclasses.fields(cls):
            t = str(f.type)
            if t.startswith("ClassVar"):
                continue
            if t in _SCALARS:
                kw[f.name] = _SCALARS[t]
            elif "ndarray" in t:
                kw[f.name] = np.zeros(0, dtype=np.int8)
            else:
                kw[f.name] = build(T[t.replace("__msg__", "/msg/")])
        return cls(**kw)

    return build(T[type_name])


class Future:
    def __init__(self, result=None):
        self.value, self.callbacks = result, []

    def result(self):
        return self.value

    def add_done_callback(self, cb):
        self.callbacks.append(cb)

    def finish(self, value):
        self.value = value
        for cb in self.callbacks:
            cb(self)


class Publisher:
    def __init__(self):
        self.sent = []

    def publish(self, msg):
        self.sent.append(msg)


class Node:
    overrides: dict = {}

    def __init__(self, name):
        self.name, self.declared, self.errors = name, {}, []
        self.pubs, self.subs, self.srvs, self.timers, self.now_s = {}, {}, {}, [], 0.0

    def declare_parameter(self, name, value):
        self.declared[name] = Node.overrides.get(name, value)

    def get_parameter(self, name):
        return types.SimpleNamespace(value=self.declared[name])

    def get_logger(self):
        return types.SimpleNamespace(error=self.errors.append, info=lambda m: None)

    def get_clock(self):
        ns = int(self.now_s * 1e9)
        stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        return types.SimpleNamespace(now=lambda: types.SimpleNamespace(nanoseconds=ns, to_msg=lambda: stamp))

    def create_publisher(self, _type, topic, _qos):
        return self.pubs.setdefault(topic, Publisher())

    def create_subscription(self, _type, topic, cb, _qos):
        self.subs[topic] = cb

    def create_service(self, _type, name, cb):
        self.srvs[name] = cb

    def create_timer(self, _period, cb):
        self.timers.append(cb)


class ActionClient:
    last = None

    def __init__(self, _node, _type, name):
        self.name, self.ready, self.sent = name, True, []
        ActionClient.last = self

    def server_is_ready(self):
        return self.ready

    def send_goal_async(self, goal):
        fut = Future()
        self.sent.append((goal, fut))
        return fut


class TransformException(Exception):
    pass


class Buffer:
    transform = None

    def lookup_transform(self, target, source, _time):
        if Buffer.transform is None:
            raise TransformException(
                f'"{source}" passed to lookupTransform argument source_frame does not exist'
            )
        return Buffer.transform


@pytest.fixture
def standins(monkeypatch):
    def module(name, **attrs):
        m = types.ModuleType(name)
        m.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, m)

    enum = types.SimpleNamespace(TRANSIENT_LOCAL=1, RELIABLE=1)
    module("rclpy")
    module("rclpy.node", Node=Node)
    module("rclpy.action", ActionClient=ActionClient)
    module("rclpy.qos", QoSProfile=lambda **kw: kw, DurabilityPolicy=enum, ReliabilityPolicy=enum)
    module("rclpy.time", Time=lambda: 0)
    module(
        "tf2_ros",
        Buffer=Buffer,
        TransformListener=lambda buf, node: None,
        TransformException=TransformException,
    )
    goal_type = types.SimpleNamespace(
        Goal=lambda: types.SimpleNamespace(pose=new("geometry_msgs/msg/PoseStamped"))
    )
    module("nav2_msgs")
    module("nav2_msgs.action", NavigateToPose=goal_type)
    module("nav_msgs")
    module("nav_msgs.msg", OccupancyGrid=T["nav_msgs/msg/OccupancyGrid"])
    module("std_msgs")
    module(
        "std_msgs.msg",
        Bool=T["std_msgs/msg/Bool"],
        String=lambda data="": T["std_msgs/msg/String"](data=data),
    )
    module("std_srvs")
    module("std_srvs.srv", SetBool=object)
    Buffer.transform = None
    Node.overrides = {"planner_frequency": 2.0, "return_to_init": True}
    yield


def test_ros2_node_explores_the_simulator_robot_through_its_callbacks(standins):
    from frontier4d.robot.ros import ros2

    node = ros2.make_node()
    client = ActionClient.last
    assert client.name == "navigate_to_pose" and node.declared["costmap_topic"] == "map"
    robot = SimRobot("generated:3:small", seed=0, offset_xy=(-3.0, -2.0))

    def state():
        return json.loads(node.pubs["~/status"].sent[-1].data)

    def feed():
        snap = robot.occupancy()
        msg = new("nav_msgs/msg/OccupancyGrid")
        msg.header.frame_id = "map"
        node.subs["map"](fill_occupancy_grid(msg, snap.grid, snap.resolution_m, snap.origin))
        tf = new("geometry_msgs/msg/TransformStamped")
        Buffer.transform = fill_pose(tf, *robot.pose())

    tick = node.timers[0]
    client.ready = False
    tick()
    assert state()["state"] == "waiting_for_navigation"
    client.ready = True
    tick()
    assert state()["state"] == "waiting_for_map"
    snap = robot.occupancy()
    short = fill_occupancy_grid(new("nav_msgs/msg/OccupancyGrid"), snap.grid, 0.05, snap.origin)
    short.data = short.data[:-2]
    node.subs["map"](short)
    assert "data has 16382" in node.errors[-1]
    feed()
    Buffer.transform = None
    tick()
    assert state()["state"] == "waiting_for_pose" and "no transform map -> base_link" in node.errors[-1]

    states = []
    for _ in range(60):
        node.now_s += 0.5
        feed()
        tick()
        states.append(state()["state"])
        while client.sent:  # the navigation stack: accept, drive, report; the node replans at once
            goal_msg, accepted = client.sent.pop(0)
            assert goal_msg.pose.header.frame_id == "map"
            result = Future()
            handle = types.SimpleNamespace(accepted=True, get_result_async=lambda r=result: r)
            handle.cancel_goal_async = lambda: None
            accepted.finish(handle)
            ok, _ = robot.drive(pose_from_msg(goal_msg.pose))
            feed()
            result.finish(types.SimpleNamespace(status=4 if ok else 6))
            states.append(state()["state"])
        if states[-1] == "done":
            break
    assert states[-1] == "done" and "returning" in states
    assert robot.stats()["explored_ratio"] >= 0.95 and robot.stats()["goals_in_obstacle"] == 0
    home = robot.start_pose
    assert np.hypot(robot.pose()[0] - home[0], robot.pose()[1] - home[1]) <= 0.3 + 1e-9

    resp = node.srvs["~/pause"](
        types.SimpleNamespace(data=True), types.SimpleNamespace(success=False, message="")
    )
    assert resp.success and state()["state"] == "paused"
    node.subs["~/resume"](types.SimpleNamespace(data=True))
    assert state()["state"] != "paused"
