"""The ROS 2 explorer node (rclpy; goals to Nav2's ``NavigateToPose`` action), a thin adapter over
:class:`~frontier4d.robot.ros.loop.ExploreController`, as the ROS 1 node is.

Run: ``python -m frontier4d.robot.ros.ros2 --ros-args -p policy:=stour -p planner_frequency:=1.0``
(parameters: :data:`~frontier4d.robot.ros.loop.ROS_PARAMETERS`; ``policy_options`` is a JSON string).

Interface (``~`` = the node's private namespace):

* subscribes ``costmap_topic`` (default ``map``, ``nav_msgs/msg/OccupancyGrid``, reliable and transient
  local, as map_server and slam_toolbox publish it) and ``~/resume`` (``std_msgs/msg/Bool``: false
  pauses, true resumes);
* reads the robot's pose from tf (``global_frame`` -> ``robot_base_frame``);
* action client of ``navigate_to_pose`` (``nav2_msgs/action/NavigateToPose``); a rejected or aborted goal
  is blacklisted;
* publishes ``~/status`` (``std_msgs/msg/String``, JSON, transient local) every planning tick;
* service ``~/pause`` (``std_srvs/srv/SetBool``).

A map whose data does not match its size, no transform, or a pose outside the map is logged with the
node's logger and the node keeps serving. (DDS never delivers a message of another type on the topic.)

Not run live here: rclpy does not install on this machine; the message conversion it shares with the
ROS 1 node is tested on rosbags' ROS 2 message types (``tests/robot/test_ros_convert.py``).
"""

from __future__ import annotations

import json
import sys
from typing import Any

from frontier4d.errors import Frontier4DError
from frontier4d.robot.explorer import Explorer
from frontier4d.robot.ros.convert import fill_pose, pose_from_msg
from frontier4d.robot.ros.loop import (
    ABORTED,
    CANCELED,
    ROS_PARAMETERS,
    SUCCEEDED,
    Command,
    ExploreController,
    NodeParams,
    params_from,
)

#: action_msgs/GoalStatus codes -> the controller's outcomes.
_OUTCOMES = {4: SUCCEEDED, 5: CANCELED, 6: ABORTED}


def make_node() -> Any:
    """The explorer as an ``rclpy.node.Node`` (call after ``rclpy.init()``)."""
    # ROS 2 is no dependency of frontier4d: rclpy and the message packages come from a sourced ROS 2
    # install, so they are imported when the node is made, never when frontier4d is
    try:
        import tf2_ros
        from nav2_msgs.action import NavigateToPose
        from nav_msgs.msg import OccupancyGrid
        from rclpy.action import ActionClient
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.time import Time
        from std_msgs.msg import Bool, String
        from std_srvs.srv import SetBool
    except ImportError as exc:
        raise ImportError(f"the ROS 2 explorer needs rclpy, tf2_ros, nav2_msgs and std_srvs: {exc}") from None

    latched = QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )

    class Ros2Explorer(Node):
        """The node's ROS 2 side; ``controller`` holds the logic."""

        def __init__(self) -> None:
            super().__init__("explore")
            defaults = NodeParams()
            for ros_name, field in ROS_PARAMETERS:
                value = getattr(defaults, field)
                self.declare_parameter(ros_name, json.dumps(value) if isinstance(value, dict) else value)
            params = params_from(lambda name, _default: self.get_parameter(name).value)
            self.params = params
            log = self.get_logger()
            self.controller = ExploreController(Explorer(params.explorer_config()), params, log.error)
            self._tf = tf2_ros.Buffer()
            self._tf_listener = tf2_ros.TransformListener(self._tf, self)
            self._client = ActionClient(self, NavigateToPose, "navigate_to_pose")
            self._handle: Any = None
            self._status_pub = self.create_publisher(String, "~/status", latched)
            self.create_subscription(OccupancyGrid, params.map_topic, self._on_map, latched)
            self.create_subscription(Bool, "~/resume", lambda m: self._set_paused(not m.data), 1)
            self.create_service(SetBool, "~/pause", self._on_pause)
            self.create_timer(1.0 / params.planner_frequency_hz, self._on_timer)
            log.info(
                f"frontier4d explorer: policy {params.policy}, map {params.map_topic}, goals to "
                "navigate_to_pose"
            )

        def _on_map(self, msg: Any) -> None:
            self.controller.on_map(msg, msg.header.frame_id or None)

        def _on_pause(self, req: Any, resp: Any) -> Any:
            self._set_paused(bool(req.data))
            resp.success, resp.message = True, "paused" if req.data else "resumed"
            return resp

        def _set_paused(self, paused: bool) -> None:
            self._run(self.controller.set_paused(paused))
            self._publish_status()

        def _on_timer(self) -> None:
            ctl = self.controller
            if not self._client.server_is_ready():
                ctl.state = "waiting_for_navigation"
                ctl.error("the navigate_to_pose action server is not available yet")
                self._publish_status()
                return
            pose = None
            if ctl.map is not None and not ctl.paused:
                p = self.params
                try:
                    pose = pose_from_msg(
                        self._tf.lookup_transform(p.global_frame, p.robot_base_frame, Time())
                    )
                except tf2_ros.TransformException as exc:
                    ctl.error(f"no transform {p.global_frame} -> {p.robot_base_frame}: {exc}")
            try:
                self._run(ctl.tick(self.get_clock().now().nanoseconds * 1e-9, pose))
            except Frontier4DError as exc:
                ctl.error(f"planning step failed: {exc}")
            self._publish_status()

        def _run(self, commands: list[Command]) -> None:
            for cmd in commands:
                if cmd.kind == "cancel":
                    if self._handle is not None:
                        self._handle.cancel_goal_async()
                        self._handle = None
                    continue
                goal = NavigateToPose.Goal()
                goal.pose.header.frame_id = self.params.global_frame
                goal.pose.header.stamp = self.get_clock().now().to_msg()
                fill_pose(goal.pose, *cmd.goal)
                g = cmd.goal
                self._client.send_goal_async(goal).add_done_callback(lambda f, g=g: self._on_accepted(g, f))

        def _on_accepted(self, goal: tuple[float, float, float], future: Any) -> None:
            handle = future.result()
            if not handle.accepted:
                self.controller.on_goal_result(goal, ABORTED, "rejected by navigate_to_pose")
                self._publish_status()
                return
            self._handle = handle
            handle.get_result_async().add_done_callback(lambda f: self._on_result(goal, f))

        def _on_result(self, goal: tuple[float, float, float], future: Any) -> None:
            status = int(future.result().status)
            self.controller.on_goal_result(goal, _OUTCOMES.get(status, ABORTED), f"status {status}")
            if self.controller.active is None:  # it was the active goal: replan at once, as explore_lite
                self._on_timer()

        def _publish_status(self) -> None:
            self._status_pub.publish(String(data=self.controller.status_json()))

    return Ros2Explorer()


def main(argv: list[str] | None = None) -> int:
    """``rclpy.init``, spin the node; 2 with one logged line on a bad parameter or policy."""
    try:
        import rclpy  # from the ROS 2 install, as in make_node
    except ImportError as exc:
        print(
            f"frontier4d: error: the ROS 2 explorer needs rclpy (source a ROS 2 setup.bash): {exc}",
            file=sys.stderr,
        )
        return 2
    rclpy.init(args=sys.argv if argv is None else argv)
    try:
        node = make_node()
    except Frontier4DError as exc:
        print(f"frontier4d: error: {exc}", file=sys.stderr)
        rclpy.shutdown()
        return 2
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())

__all__ = ["main", "make_node"]
