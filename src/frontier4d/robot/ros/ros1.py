"""The ROS 1 explorer node (rospy; goals to move_base's ``MoveBaseAction``), a thin adapter over
:class:`~frontier4d.robot.ros.loop.ExploreController`.

Run: ``python -m frontier4d.robot.ros.ros1 [_policy:=stour] [_planner_frequency:=1.0] ...``
(``rosrun``-style private parameters, :data:`~frontier4d.robot.ros.loop.ROS_PARAMETERS`).

Interface (names relative to the node's namespace; ``~`` = the node's private namespace):

* subscribes ``costmap_topic`` (default ``map``, ``nav_msgs/OccupancyGrid``; received as any type, so a
  message of another type is logged and skipped instead of never connecting), ``~resume``
  (``std_msgs/Bool``, explore_lite's: false pauses, true resumes);
* reads the robot's pose from tf (``global_frame`` -> ``robot_base_frame``);
* action client of ``move_base`` (``move_base_msgs/MoveBaseAction``): one goal at a time, in
  ``global_frame``; an aborted or rejected goal is blacklisted;
* publishes ``~status`` (``std_msgs/String``, one JSON object per planning tick, latched:
  :meth:`ExploreController.status`);
* service ``~pause`` (``std_srvs/SetBool``: true pauses and cancels the goal, false resumes).

Bad input (a map of the wrong type or size, no transform, a pose outside the map) is logged with
``rospy.logerr`` (repeats throttled) and the node keeps serving.
"""

from __future__ import annotations

import queue
import sys
import threading
from typing import Any

from frontier4d.errors import Frontier4DError
from frontier4d.robot.explorer import Explorer
from frontier4d.robot.ros import import_rospy
from frontier4d.robot.ros.convert import OCCUPANCY_GRID, fill_pose, pose_from_msg
from frontier4d.robot.ros.loop import ABORTED, CANCELED, SUCCEEDED, Command, ExploreController, params_from

#: actionlib GoalStatus codes -> the controller's outcomes.
_OUTCOMES = {3: SUCCEEDED, 4: ABORTED, 5: ABORTED, 2: CANCELED, 8: CANCELED, 6: CANCELED, 7: CANCELED}


class Ros1Explorer:
    """The node's ROS side; call after ``rospy.init_node``. ``controller`` holds the logic."""

    def __init__(self) -> None:
        rospy = import_rospy()
        # ROS is no dependency of frontier4d: its packages come from the ROS install (import_rospy finds
        # Debian's), so they are imported when the node starts, never when frontier4d is
        import actionlib
        import tf2_ros
        from move_base_msgs.msg import MoveBaseAction
        from nav_msgs.msg import OccupancyGrid
        from rospy.numpy_msg import numpy_msg
        from std_msgs.msg import Bool, String
        from std_srvs.srv import SetBool, SetBoolResponse

        self._rospy = rospy
        self._SetBoolResponse = SetBoolResponse
        self._String = String
        self._grid_type = numpy_msg(OccupancyGrid)
        params = params_from(lambda name, default: rospy.get_param("~" + name, default))
        self.params = params
        self.controller = ExploreController(Explorer(params.explorer_config()), params, rospy.logerr)
        self._lock = threading.Lock()
        # navigation results, queued by actionlib's thread (which may hold its own lock while the timer,
        # holding ours, sends a goal) and handled at the next tick
        self._results: queue.SimpleQueue = queue.SimpleQueue()
        self._tf = tf2_ros.Buffer()
        self._tf_listener = tf2_ros.TransformListener(self._tf)
        self._tf_errors = (
            tf2_ros.LookupException,
            tf2_ros.ConnectivityException,
            tf2_ros.ExtrapolationException,
        )
        # a plain ActionClient (not the Simple one): each goal keeps its own handle, so the results of a
        # preempted goal arriving after its successor was sent are recognised as such, not logged as errors
        self._client = actionlib.ActionClient("move_base", MoveBaseAction)
        self._handle: Any = None
        self._done_state = actionlib.CommState.DONE
        self._status_pub = rospy.Publisher("~status", String, queue_size=10, latch=True)
        self._subs = [
            rospy.Subscriber(params.map_topic, rospy.AnyMsg, self._on_map, queue_size=1, buff_size=1 << 24),
            rospy.Subscriber("~resume", Bool, self._on_resume, queue_size=1),
        ]
        self._srv = rospy.Service("~pause", SetBool, self._on_pause)
        self._timer = rospy.Timer(rospy.Duration(1.0 / params.planner_frequency_hz), self._on_timer)
        # a finished goal is replanned at once (explore_lite does too), not at the next planning tick
        self._poll = rospy.Timer(rospy.Duration(0.1), self._on_poll)
        rospy.on_shutdown(self._on_shutdown)
        rospy.loginfo(
            f"frontier4d explorer: policy {params.policy}, map {params.map_topic}, "
            f"{params.global_frame} -> {params.robot_base_frame}, goals to move_base"
        )

    # ------------------------------------------------------------------ callbacks
    def _on_map(self, raw: Any) -> None:
        kind = raw._connection_header.get("type", "?") if raw._connection_header else "?"
        with self._lock:
            if kind != OCCUPANCY_GRID:
                self.controller.reject_map(f"expected a {OCCUPANCY_GRID} message, got {kind}")
                return
            msg = self._grid_type()
            try:
                msg.deserialize(raw._buff)
            except Exception as exc:  # genpy.DeserializationError, struct.error: a truncated message
                self.controller.reject_map(f"not a readable {OCCUPANCY_GRID}: {exc}")
                return
            self.controller.on_map(msg, msg.header.frame_id or None)

    def _on_resume(self, msg: Any) -> None:
        self._set_paused(not msg.data)

    def _on_pause(self, req: Any) -> Any:
        self._set_paused(bool(req.data))
        return self._SetBoolResponse(True, "paused" if req.data else "resumed")

    def _set_paused(self, paused: bool) -> None:
        with self._lock:
            self._run(self.controller.set_paused(paused))
            self._publish_status()

    def _on_timer(self, _event: Any) -> None:
        rospy = self._rospy
        if rospy.is_shutdown():  # connections are closing: nothing to plan for, nothing to report
            return
        with self._lock:
            ctl = self.controller
            if not self._client.wait_for_server(rospy.Duration(0.05)):
                ctl.state = "waiting_for_navigation"
                ctl.error("the move_base action server is not available yet")
                self._publish_status()
                return
            while not self._results.empty():
                ctl.on_goal_result(*self._results.get())
            pose = self._pose() if ctl.map is not None and not ctl.paused else None
            try:
                self._run(ctl.tick(rospy.get_time(), pose))
            except Frontier4DError as exc:  # a report_failure() the explorer refused, say
                ctl.error(f"planning step failed: {exc}")
            self._publish_status()

    def _on_poll(self, event: Any) -> None:
        if not self._results.empty():
            self._on_timer(event)

    def _on_transition(self, goal: tuple[float, float, float], handle: Any) -> None:
        if handle.get_comm_state() != self._done_state:
            return
        state = int(handle.get_goal_status())
        self._results.put((goal, _OUTCOMES.get(state, ABORTED), handle.get_goal_status_text()))

    def _on_shutdown(self) -> None:
        if self._handle is not None:
            self._handle.cancel()

    # ------------------------------------------------------------------ helpers
    def _pose(self) -> tuple[float, float, float] | None:
        rospy = self._rospy
        p = self.params
        try:
            tf = self._tf.lookup_transform(
                p.global_frame, p.robot_base_frame, rospy.Time(0), rospy.Duration(0.1)
            )
        except self._tf_errors as exc:
            self.controller.error(f"no transform {p.global_frame} -> {p.robot_base_frame}: {exc}")
            return None
        return pose_from_msg(tf)

    def _run(self, commands: list[Command]) -> None:
        from move_base_msgs.msg import MoveBaseGoal  # a ROS package, as in __init__

        for cmd in commands:
            if cmd.kind == "cancel":
                if self._handle is not None:
                    self._handle.cancel()
                    self._handle = None
            else:
                goal = MoveBaseGoal()
                goal.target_pose.header.frame_id = self.params.global_frame
                goal.target_pose.header.stamp = self._rospy.Time.now()
                fill_pose(goal.target_pose, *cmd.goal)
                g = cmd.goal
                self._handle = self._client.send_goal(
                    goal, transition_cb=lambda h, g=g: self._on_transition(g, h)
                )

    def _publish_status(self) -> None:
        self._status_pub.publish(self._String(data=self.controller.status_json()))


def main(argv: list[str] | None = None) -> int:
    """Start the node (``rospy.init_node("explore")``) and spin; 2 with one logged line on a bad
    parameter or policy."""
    try:
        rospy = import_rospy()
    except ImportError as exc:
        print(f"frontier4d: error: {exc}", file=sys.stderr)
        return 2
    rospy.init_node("explore", argv=sys.argv if argv is None else argv)
    try:
        Ros1Explorer()
    except Frontier4DError as exc:
        rospy.logfatal(f"frontier4d explorer: {exc}")
        return 2
    rospy.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())

__all__ = ["Ros1Explorer", "main"]
