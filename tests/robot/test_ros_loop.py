"""The explorer node's ROS-free logic (ExploreController, NodeParams) and the simulator robot, driven
in-process with rosbags' ROS 2 messages: what both ROS nodes run, without a ROS install."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from frontier4d.errors import ConfigError
from frontier4d.robot import Explorer
from frontier4d.robot.ros.convert import fill_occupancy_grid
from frontier4d.robot.ros.loop import (
    ABORTED,
    ROS_PARAMETERS,
    SUCCEEDED,
    Command,
    ExploreController,
    NodeParams,
    params_from,
)
from frontier4d.robot.ros.sim_robot import SimRobot

typesys = pytest.importorskip("rosbags.typesys")
TS = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
T = TS.types
MAP = "generated:3:small"
OFFSET = (-3.0, -2.0)


def grid_msg(snap=None, frame: str = "map"):
    """A rosbags ROS 2 OccupancyGrid of a :class:`RobotMap` (or an empty one)."""
    stamp = T["builtin_interfaces/msg/Time"](sec=0, nanosec=0)
    origin = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
    )
    info = T["nav_msgs/msg/MapMetaData"](
        map_load_time=stamp, resolution=0.05, width=0, height=0, origin=origin
    )
    header = T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)
    msg = T["nav_msgs/msg/OccupancyGrid"](header=header, info=info, data=np.zeros(0, dtype=np.int8))
    if snap is not None:
        fill_occupancy_grid(msg, snap.grid, snap.resolution_m, snap.origin)
    return msg


def controller(**kw):
    params = NodeParams(**kw)
    logs: list[str] = []
    clock = [0.0]
    ctl = ExploreController(Explorer(params.explorer_config()), params, logs.append, clock=lambda: clock[0])
    return ctl, logs, clock


@pytest.fixture
def robot() -> SimRobot:
    return SimRobot(MAP, seed=0, offset_xy=OFFSET)


def test_params_from_ros_names():
    given = {
        "planner_frequency": 3,
        "policy_options": '{"discount": 0.5}',
        "costmap_topic": "/costmap",
        "policy": "tour",
        "replan_area_m2": 4,
        "real_map": True,
    }
    p = params_from(lambda name, default: given.get(name, default))
    assert p.planner_frequency_hz == 3.0 and isinstance(p.planner_frequency_hz, float)
    assert p.policy_options == {"discount": 0.5} and p.map_topic == "/costmap"
    cfg = p.explorer_config()
    assert cfg.policy == "tour" and cfg.policy_kwargs == {"discount": 0.5} and cfg.min_frontier_size_m == 0.5
    assert cfg.replan_area_m2 == 4.0
    assert cfg.state is not None and cfg.state.min_frontier_cells == 8
    assert NodeParams().explorer_config().state is None
    assert {name for name, _ in ROS_PARAMETERS} >= {
        "planner_frequency",
        "progress_timeout",
        "min_frontier_size",
        "return_to_init",
        "robot_base_frame",
        "costmap_topic",
        "policy",
    }
    with pytest.raises(ConfigError, match="return_to_init must be a bool"):
        params_from(lambda name, default: "yes" if name == "return_to_init" else default)
    with pytest.raises(ConfigError, match="policy_options is not JSON"):
        params_from(lambda name, default: "{" if name == "policy_options" else default)
    with pytest.raises(ConfigError, match="planner_frequency_hz must be a finite number > 0"):
        params_from(lambda name, default: 0.0 if name == "planner_frequency" else default)


def test_bad_input_is_logged_and_the_controller_keeps_serving(robot):
    ctl, logs, clock = controller()
    snap = robot.occupancy()
    assert ctl.tick(0.0, robot.pose()) == [] and ctl.state == "waiting_for_map"
    short = grid_msg(snap)
    short.data = short.data[:-1]
    assert not ctl.on_map(short)
    assert "map message ignored" in logs[-1] and "data has" in logs[-1]
    pose_msg = T["geometry_msgs/msg/PoseStamped"](header=grid_msg().header, pose=grid_msg().info.origin)
    assert not ctl.on_map(pose_msg)
    assert "expected a nav_msgs/OccupancyGrid message" in logs[-1]
    assert not ctl.on_map(grid_msg(snap, frame="odom"), "odom")
    assert "global_frame" in logs[-1]
    assert ctl.map is None and ctl.map_errors == 3
    assert ctl.on_map(grid_msg(snap), "map") and ctl.map is not None
    assert ctl.tick(1.0, None) == [] and ctl.state == "waiting_for_pose"
    n = len(logs)
    assert ctl.tick(2.0, (100.0, 100.0, 0.0)) == [] and ctl.state == "error"
    assert len(logs) == n + 1 and "no goal this time" in logs[-1]
    ctl.tick(3.0, (100.0, 100.0, 0.0))
    assert len(logs) == n + 1  # the same error again within log_repeat_s: not logged twice
    clock[0] = 11.0
    ctl.tick(4.0, (100.0, 100.0, 0.0))
    assert len(logs) == n + 2
    # a bad map later does not replace the good one
    assert not ctl.on_map(short)
    cmds = ctl.tick(5.0, robot.pose())
    assert [c.kind for c in cmds] == ["send"] and ctl.state == "exploring"
    status = json.loads(ctl.status_json())
    assert status["state"] == "exploring" and status["goals_sent"] == 1
    assert status["map_errors"] == 4 and status["maps_received"] == 5
    assert status["goal"]["x"] == pytest.approx(cmds[0].goal[0])


def test_same_goal_is_kept_and_no_progress_blacklists_it(robot):
    ctl, logs, _ = controller(progress_timeout_s=5.0)
    ctl.on_map(grid_msg(robot.occupancy()))
    pose = robot.pose()
    [first] = ctl.tick(0.0, pose)
    assert ctl.tick(1.0, pose) == []  # the explorer keeps its goal: nothing resent
    assert ctl.tick(4.5, pose) == [] and ctl.goals_failed == 0
    assert ctl.tick(5.5, pose) == [Command("cancel")]
    assert ctl.goals_failed == 1 and "no progress" in logs[-1]
    assert any(math.hypot(b[0] - first.goal[0], b[1] - first.goal[1]) < 1e-9 for b in ctl.explorer.blacklist)
    [second] = ctl.tick(7.0, pose)
    assert second.kind == "send"
    assert math.hypot(second.goal[0] - first.goal[0], second.goal[1] - first.goal[1]) > 0.5


def test_aborted_goal_is_blacklisted_and_stale_results_ignored(robot):
    ctl, logs, _ = controller()
    ctl.on_map(grid_msg(robot.occupancy()))
    [cmd] = ctl.tick(0.0, robot.pose())
    ctl.on_goal_result((cmd.goal[0] + 3.0, cmd.goal[1], 0.0), ABORTED, "an older goal")
    assert ctl.goals_failed == 0 and ctl.active == cmd.goal
    ctl.on_goal_result(cmd.goal, ABORTED, "stuck")
    assert ctl.goals_failed == 1 and ctl.active is None and "stuck" in logs[-1]
    assert len(ctl.explorer.blacklist) == 1


def test_pause_cancels_and_resume_plans_again(robot):
    ctl, _, _ = controller()
    ctl.on_map(grid_msg(robot.occupancy()))
    assert ctl.tick(0.0, robot.pose())[0].kind == "send"
    assert ctl.set_paused(True) == [Command("cancel")] and ctl.state == "paused"
    assert ctl.tick(1.0, robot.pose()) == [] and ctl.status()["state"] == "paused"
    assert ctl.set_paused(False) == []
    assert ctl.tick(2.0, robot.pose())[0].kind == "send" and ctl.goals_sent == 2


def test_sim_robot_refuses_goals_outside_the_map_and_stops_when_preempted(robot):
    assert robot.drive((50.0, 50.0, 0.0)) == (False, "outside_map")
    start = robot.pose()
    x, y, _ = start
    assert robot.drive((x + 1.0, y, 0.0), preempted=lambda: True) == (False, "preempted")
    assert robot.pose() == start and robot.goals_received == 2


def test_closed_loop_in_process_explores_and_returns_home(robot):
    """The node's logic on the simulator robot, no ROS: 95% explored, every goal on free ground, then the
    way back to the start (return_to_init), then done."""
    ctl, logs, _ = controller(return_to_init=True)
    states = []
    for t in range(60):
        ctl.on_map(grid_msg(robot.occupancy()), "map")
        ctl.tick(float(t), robot.pose())
        states.append(ctl.state)
        if ctl.state == "done":
            break
        goal = ctl.active
        ok, why = robot.drive(goal)
        ctl.on_goal_result(goal, SUCCEEDED if ok else ABORTED, why)
    stats = robot.stats()
    assert ctl.state == "done", states
    assert stats["explored_ratio"] >= 0.95
    assert stats["goals_in_obstacle"] == 0 and stats["goals_in_unknown"] == 0
    assert "returning" in states and stats["goals_received"] == ctl.goals_sent
    home = robot.start_pose
    assert math.hypot(robot.pose()[0] - home[0], robot.pose()[1] - home[1]) <= 0.3 + 1e-9


def test_importing_the_nodes_imports_no_ros():
    """``import frontier4d`` and the node modules load without rospy / rclpy (imported when a node starts)."""
    import subprocess
    import sys

    code = (
        "import sys, frontier4d, frontier4d.robot.ros.ros1, frontier4d.robot.ros.ros2, "
        "frontier4d.robot.ros.sim_robot\n"
        "ros = sorted(m for m in sys.modules if m.split('.')[0] in "
        "('rospy', 'rclpy', 'actionlib', 'tf2_ros', 'genpy', 'nav_msgs'))\n"
        "assert not ros, ros"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_ros2_node_without_rclpy_says_so(capsys):
    import importlib.util

    from frontier4d.robot.ros import ros2

    if importlib.util.find_spec("rclpy") is not None:
        pytest.skip("rclpy is installed here")
    assert ros2.main([]) == 2
    assert "the ROS 2 explorer needs rclpy" in capsys.readouterr().err
