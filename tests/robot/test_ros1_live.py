"""The ROS 1 nodes live on a real rosmaster (127.0.0.1, a free port): the simulator robot
(frontier4d.robot.ros.sim_robot: /map at 0.05 m, odom, tf, a move_base action server) and the explorer
node (frontier4d.robot.ros.ros1), observed through ROS topics only. ``make test-ros`` installs ROS 1
(Debian's ros-core and python3-* packages) and runs these; without them they skip, saying why."""

from __future__ import annotations

import math
import os
import time

import pytest
from ros_launch import Latest, RosGraph, ros1_missing, wait_for

pytestmark = pytest.mark.ros  # both tests are slow too (~40 s and ~2 min): make test-ros runs them

MAP = "generated:3:small"
#: the closed loop's map: a 16 m x 16 m generated floor plan (~1 min at 0.02 s per primitive command)
LOOP_MAP = "generated:3"
SIM = "frontier4d.robot.ros.sim_robot"
EXPLORER = "frontier4d.robot.ros.ros1"
#: an explorer node starting cold compiles the numba kernels of the state: allow for it
START_S = 90.0


@pytest.fixture(scope="module")
def ros_master(tmp_path_factory):
    """(rospy, graph): a rosmaster, and this test process joined to it as a node."""
    reason = ros1_missing()
    if reason is not None:
        pytest.skip(reason)
    from frontier4d.robot.ros import import_rospy

    rospy = import_rospy()
    graph = RosGraph(tmp_path_factory.mktemp("ros"))
    saved = {k: os.environ.get(k) for k in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOME", "ROS_LOG_DIR")}
    os.environ.update({k: graph.env[k] for k in saved})
    try:
        rospy.init_node("frontier4d_test", anonymous=True, disable_signals=True)
        yield rospy, graph
    finally:
        rospy.signal_shutdown("tests done")
        graph.close()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@pytest.fixture
def ros(ros_master):
    """:func:`ros_master`, and every node the test started stopped at its end, passed or not (tf is one
    global tree: a robot left running would give the next test's frames a second parent)."""
    yield ros_master
    ros_master[1].stop_nodes()


def _grid(rospy, width, height, data, origin_xy=(0.0, 0.0)):
    from nav_msgs.msg import OccupancyGrid

    msg = OccupancyGrid()
    msg.header.frame_id = "map"
    msg.header.stamp = rospy.Time.now()
    msg.info.width, msg.info.height, msg.info.resolution = width, height, 0.05
    msg.info.origin.position.x, msg.info.origin.position.y = origin_xy
    msg.info.origin.orientation.w = 1.0
    msg.data = data
    return msg


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_explorer_node_survives_bad_input_then_explores(ros):
    """A map of the wrong type, one whose data does not match width x height, no transform to the robot,
    and a map the robot is not on are logged and survived; the next good map is explored; pause / resume
    work over ROS."""
    rospy, graph = ros
    import tf2_ros
    from geometry_msgs.msg import TransformStamped
    from nav_msgs.msg import OccupancyGrid
    from std_msgs.msg import Bool, String
    from std_srvs.srv import SetBool

    sim = {
        "map": MAP,
        "seed": 1,
        "step_period": 0.05,
        "offset_x": -3.0,
        "offset_y": -2.0,
        "base_frame": "b_footprint",
    }
    graph.node("sim_b", SIM, "/b", sim)
    graph.node(
        "explore_b",
        EXPLORER,
        "/b",
        {"costmap_topic": "relay_map", "planner_frequency": 4.0, "robot_base_frame": "b_base_link"},
    )
    status = Latest(rospy, "/b/explore/status", String, json_data=True)
    stats = Latest(rospy, "/b/sim_robot/stats", String, json_data=True)
    wait_for(
        lambda: status.msg and status.msg["state"] == "waiting_for_map",
        START_S,
        "the explorer to wait for a map",
        graph,
    )

    wrong = rospy.Publisher("/b/relay_map", String, queue_size=1, latch=True)
    wait_for(lambda: wrong.get_num_connections() > 0, 10, "the explorer to subscribe", graph)
    wrong.publish(String(data="not a map"))
    wait_for(lambda: status.msg["map_errors"] >= 1, 10, "the wrong-type map to be refused", graph)
    assert "expected a nav_msgs/OccupancyGrid message, got std_msgs/String" in status.msg["last_error"]
    wrong.unregister()

    pub = rospy.Publisher("/b/relay_map", OccupancyGrid, queue_size=1, latch=True)
    wait_for(lambda: pub.get_num_connections() > 0, 10, "the explorer to subscribe again", graph)
    pub.publish(_grid(rospy, 20, 10, [0] * 150))
    wait_for(lambda: status.msg["map_errors"] >= 2, 10, "the short map to be refused", graph)
    assert "20 x 10 = 200 cells, data has 150" in status.msg["last_error"]
    assert status.msg["state"] == "waiting_for_map"

    pub.publish(_grid(rospy, 20, 20, [0] * 400, origin_xy=(50.0, 50.0)))  # the robot is not on it
    # the robot publishes odom -> b_footprint: no transform map -> b_base_link yet (frames of this test's
    # own, so the static link below cannot give the next test's base_link a second parent)
    wait_for(lambda: status.msg["state"] == "waiting_for_pose", 10, "the missing-transform state", graph)
    assert "no transform map -> b_base_link" in status.msg["last_error"]
    link = TransformStamped()
    link.header.stamp = rospy.Time.now()
    link.header.frame_id, link.child_frame_id = "b_footprint", "b_base_link"
    link.transform.rotation.w = 1.0
    static = tf2_ros.StaticTransformBroadcaster()
    static.sendTransform(link)
    wait_for(lambda: status.msg["state"] == "error", 10, "the pose-outside-the-map error", graph)
    assert "no goal this time" in status.msg["last_error"] and "outside the map" in status.msg["last_error"]
    assert graph.alive("explore_b") and stats.msg["goals_received"] == 0

    relay = rospy.Subscriber("/b/map", OccupancyGrid, pub.publish, queue_size=1)
    wait_for(lambda: stats.msg["goals_received"] >= 1, 60, "a goal on the good map", graph)
    wait_for(lambda: status.msg["state"] == "exploring", 10, "the explorer to explore", graph)

    pause = rospy.ServiceProxy("/b/explore/pause", SetBool)
    pause.wait_for_service(10)
    assert pause(True).success
    wait_for(lambda: status.msg["state"] == "paused", 10, "paused", graph)
    sent = status.msg["goals_sent"]
    time.sleep(1.0)
    assert status.msg["state"] == "paused" and status.msg["goals_sent"] == sent
    resume = rospy.Publisher("/b/explore/resume", Bool, queue_size=1, latch=True)
    resume.publish(Bool(data=True))
    wait_for(lambda: status.msg["goals_sent"] > sent, 20, "a goal after resume", graph)
    assert graph.alive("explore_b") and graph.alive("sim_b")
    relay.unregister()


@pytest.mark.slow
@pytest.mark.timeout(420)
@pytest.mark.parametrize("policy", ["stour", "dgcnn"])
def test_closed_loop_explores_95_percent_through_ros(ros, policy):
    """roscore + the simulator robot + the explorer node (a planner, and the shipped learned policy): 95%
    of the map explored through /map, tf and move_base alone, no goal inside an obstacle, and the status
    topic says done."""
    rospy, graph = ros
    from move_base_msgs.msg import MoveBaseActionGoal
    from std_msgs.msg import String

    from frontier4d.robot.ros.convert import pose_from_msg
    from frontier4d.robot.ros.sim_robot import SimRobot

    ns, sim_name, explorer_name = f"/{policy}", f"sim_{policy}", f"explore_{policy}"
    status = Latest(rospy, f"{ns}/explore/status", String, json_data=True)
    stats = Latest(rospy, f"{ns}/sim_robot/stats", String, json_data=True)
    goals = Latest(rospy, f"{ns}/move_base/goal", MoveBaseActionGoal)
    t0 = time.monotonic()
    graph.node(
        sim_name,
        SIM,
        ns,
        {
            "map": LOOP_MAP,
            "seed": 0,
            "step_period": 0.02,
            "map_rate": 4.0,
            "offset_x": -3.0,
            "offset_y": -2.0,
        },
    )
    graph.node(explorer_name, EXPLORER, ns, {"planner_frequency": 2.0, "policy": policy})
    wait_for(lambda: goals.msg is not None, START_S, "the first goal", graph)
    t_first = time.monotonic()
    wait_for(
        lambda: status.msg and status.msg["state"] == "done" and stats.msg["explored_ratio"] >= 0.95,
        300,
        "95% explored and the explorer done",
        graph,
    )
    t_done = time.monotonic()
    t_95 = next(t for t, s in zip(stats.times, stats.all, strict=True) if s["explored_ratio"] >= 0.95)
    final, sim = status.msg, stats.msg
    assert sim["explored_ratio"] >= 0.95
    assert sim["goals_in_obstacle"] == 0 and sim["goals_in_unknown"] == 0
    assert final["reason"] in ("explored", "no_reachable_frontier")
    # every goal on the ground truth's free cells, checked here on our own copy of the map
    truth = SimRobot(LOOP_MAP, seed=0, offset_xy=(-3.0, -2.0))
    assert len(goals.all) == final["goals_sent"] == sim["goals_received"]
    for g in goals.all:
        assert g.goal.target_pose.header.frame_id == "map"
        x, y, yaw = pose_from_msg(g.goal.target_pose)
        assert truth.sim.gt[truth.goal_cell(x, y)] == 0 and math.isfinite(yaw)
    assert graph.alive(explorer_name) and graph.alive(sim_name)
    print(
        f"\nclosed loop ({policy}): explored {sim['explored_ratio']:.4f} with {final['goals_sent']} goals "
        f"({final['goals_failed']} failed and blacklisted), "
        f"{sim['path_length_m']:.1f} m, {t_95 - t_first:.1f} s from the first goal to 95%, "
        f"{t_done - t_first:.1f} s to done "
        f"({t_done - t0:.1f} s with the nodes' start-up); status {final['state']}/{final['reason']}"
    )
