"""The simulator as a ROS 1 robot and its navigation stack: what the closed-loop test explores.

:class:`SimRobot` (plain Python) is a :class:`~frontier4d.sim.Simulator` on one map that drives to
map-frame goals with the library's path follower (:func:`frontier4d.planning.decision_commands`, A* on
the belief map and the paper's path tracking), then turns to the goal's yaw, as move_base does.
:class:`Ros1SimRobot` puts it on ROS 1 with the interfaces a SLAM node, a base and move_base offer:

* ``map`` (``nav_msgs/OccupancyGrid``, latched, at ``~map_rate`` Hz while it changes): the belief at
  ``~map_resolution`` (default 0.05 m, resampled from the simulator's 1/16 m cells; -1 unknown, 0 free,
  100 occupied), in frame ``map`` (:func:`frontier4d.robot.simmap.simulator_map`);
* tf ``map -> odom`` (static: odom is the start pose) and ``odom -> base_link`` (REP 105; the child
  frame is ``~base_frame``), and ``odom`` (``nav_msgs/Odometry``), after every primitive command;
* the ``move_base`` action server (``move_base_msgs/MoveBaseAction``): one goal at a time, a new goal
  preempts the old one, feedback (``base_position``) after every command; SUCCEEDED once the robot is
  within the follower's goal tolerance (``NavConfig.goal_tolerance_m``, 0.3 m) and has turned to the
  goal's yaw, ABORTED when it cannot get there (outside the map, unreachable on its belief, stuck, the
  step budget);
* ``~stats`` (``std_msgs/String``, JSON, latched): the ground-truth explored ratio, path length, goals
  received and how many of them were inside an obstacle or in unknown space (what a test checks).

Run: ``python -m frontier4d.robot.ros.sim_robot _map:=generated:3:small _seed:=0 _step_period:=0.02``
(parameters: ``~map``, ``~seed``, ``~start_pose`` ``"x,y,yaw"``, ``~offset_x`` / ``~offset_y`` (m),
``~step_period`` (s of wall time per primitive command), ``~map_rate`` (Hz), ``~map_resolution`` (m),
``~base_frame``).
"""

from __future__ import annotations

import json
import math
import sys
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from frontier4d.config import NavConfig, SimConfig
from frontier4d.errors import ActionError, Frontier4DError
from frontier4d.grid import UNKNOWN, world_to_grid, wrap_angle
from frontier4d.maps import load_map
from frontier4d.planning import decision_commands
from frontier4d.robot import Explorer, GoalResult
from frontier4d.robot.ros import import_rospy
from frontier4d.robot.ros.convert import fill_occupancy_grid, fill_pose, pose_from_msg
from frontier4d.robot.simmap import ROS_RESOLUTION_M, RobotMap, simulator_map
from frontier4d.sim import Simulator

#: The follower's settings for a move_base-like goal: drive until reached (no stop on new area).
MOVE_BASE_NAV = NavConfig(map_change_stop_m2=math.inf, max_steps_per_decision=2000)


class SimRobot:
    """A simulated robot in a map frame shifted by ``offset_xy`` from the simulator's unpadded map frame.

    Args:
        map_spec: a map spec :func:`frontier4d.maps.load_map` reads (e.g. ``"generated:3:small"``).
        seed: the start pose's and the laser noise's seed.
        start_pose: ``(x, y, yaw)`` in the map frame; None draws one from ``seed``.
        offset_xy: the map frame's offset (metres), so the map's origin is not (0, 0) as a SLAM map's.
        config: the simulator settings (Table 1 by default).
    """

    def __init__(
        self,
        map_spec: str,
        seed: int = 0,
        start_pose: tuple[float, float, float] | None = None,
        offset_xy: tuple[float, float] = (0.0, 0.0),
        config: SimConfig | None = None,
    ) -> None:
        cfg = config if config is not None else SimConfig()
        self.offset_xy = (float(offset_xy[0]), float(offset_xy[1]))
        self.sim = Simulator(
            load_map(map_spec, meter2pixel=cfg.meter2pixel), cfg, np.random.default_rng(seed)
        )
        start = None
        if start_pose is not None:
            start = (start_pose[0] - self.offset_xy[0], start_pose[1] - self.offset_xy[1], start_pose[2])
        self.sim.reset(start_pose=start)
        self.start_pose = self.pose()
        self.goals_received = 0
        self.goals_in_obstacle = 0
        self.goals_in_unknown = 0

    def pose(self) -> tuple[float, float, float]:
        """The robot's ``(x, y, yaw)`` in the map frame."""
        x, y, th = self.sim.sim_to_map_pose(self.sim.pose)
        return x + self.offset_xy[0], y + self.offset_xy[1], float(th)

    def occupancy(self, resolution_m: float = ROS_RESOLUTION_M) -> RobotMap:
        """The belief as an OccupancyGrid at ``resolution_m``, with the pose."""
        return simulator_map(self.sim, resolution_m, self.offset_xy)

    def goal_cell(self, x_m: float, y_m: float) -> tuple[int, int]:
        """The simulator cell of the map-frame point; an ActionError when it is outside the map."""
        sx, sy = self.sim.map_to_sim(x_m - self.offset_xy[0], y_m - self.offset_xy[1])
        r, c = world_to_grid(sx, sy, self.sim.resolution_m)
        h, w = self.sim.gt.shape
        if not (math.isfinite(sx) and math.isfinite(sy) and 0 <= r < h and 0 <= c < w):
            raise ActionError(f"goal ({x_m:.3f}, {y_m:.3f}) is outside the map")
        return r, c

    def stats(self) -> dict[str, Any]:
        """Ground truth for tests: explored ratio, path length, steps, collisions and the goal counts."""
        return {
            "explored_ratio": float(self.sim.explored_ratio()),
            "path_length_m": float(self.sim.path_length_m),
            "steps": int(self.sim.steps),
            "collisions": int(self.sim.collisions),
            "goals_received": self.goals_received,
            "goals_in_obstacle": self.goals_in_obstacle,
            "goals_in_unknown": self.goals_in_unknown,
        }

    def drive(
        self,
        goal: tuple[float, float, float],
        *,
        preempted: Callable[[], bool] = lambda: False,
        on_step: Callable[[], None] = lambda: None,
        lock: Any = None,
    ) -> tuple[bool, str]:
        """Drive to the map-frame ``goal`` ``(x, y, yaw)``; ``(succeeded, reason)``, reason the follower's
        (``reached``, ``unreachable``, ``stuck``, ``max_steps``), ``outside_map`` or
        ``preempted``. Calls ``on_step()`` after every primitive command and stops when ``preempted()``;
        each command runs under ``lock`` (a ``threading.Lock``) when given."""
        lock = lock if lock is not None else threading.Lock()
        self.goals_received += 1
        try:
            rc = self.goal_cell(goal[0], goal[1])
        except ActionError:
            return False, "outside_map"
        with lock:
            if self.sim.gt[rc] != 0:
                self.goals_in_obstacle += 1
            if self.sim.belief[rc] == UNKNOWN:
                self.goals_in_unknown += 1
            gen = decision_commands(
                self.sim, rc, None, MOVE_BASE_NAV, explored_goal=math.inf, frontier_goal=False
            )
        out = None
        try:
            while True:
                if preempted():
                    return False, "preempted"
                with lock:
                    cmd = gen.send(out)
                    out = self.sim.forward() if cmd == "F" else self.sim.rotate(1 if cmd == "+" else -1)
                on_step()
        except StopIteration as stop:
            result = stop.value
        if result.reason != "reached":
            return False, result.reason
        # move_base turns to the goal's yaw at the end; a rotation step is angular_step_deg
        step = self.sim.config.angular_step_rad
        for _ in range(int(math.ceil(math.pi / step)) + 1):
            if preempted():
                return False, "preempted"
            err = wrap_angle(goal[2] - self.pose()[2])
            if abs(err) <= 0.5 * step + 1e-9:
                break
            with lock:
                self.sim.rotate(1 if err > 0 else -1)
            on_step()
        return True, result.reason


def explore_in_process(
    robot: SimRobot,
    explorer: Explorer,
    max_goals: int = 300,
    *,
    on_result: Callable[[GoalResult, RobotMap], None] | None = None,
) -> tuple[list[GoalResult], list[tuple[tuple[float, float, float], str]]]:
    """The closed loop without ROS: ``explorer`` (a :class:`frontier4d.robot.Explorer`) chooses each goal
    from ``robot``'s map alone, ``robot`` drives to it, and a goal it could not reach is reported failed
    (``explorer.report_failure``), until the explorer has no goal left or ``max_goals`` goals were sent.

    Returns ``(results, failures)``: every :class:`~frontier4d.robot.GoalResult` in order, and
    ``(goal, reason)`` for each goal the robot did not reach. ``on_result(result, map)`` is called with
    each result and the map it was chosen on, before the robot drives (a test's goal checks)."""
    results: list[GoalResult] = []
    failures: list[tuple[tuple[float, float, float], str]] = []
    for _ in range(max_goals):
        m = robot.occupancy()
        r = explorer.update(m.grid, m.resolution_m, m.origin, m.pose)
        results.append(r)
        if on_result is not None:
            on_result(r, m)
        if r.goal is None:
            break
        ok, why = robot.drive(r.goal)
        if not ok:
            failures.append((r.goal, why))
            explorer.report_failure(r.goal[:2])
    return results, failures


class Ros1SimRobot:
    """:class:`SimRobot` on ROS 1 (module docstring); call after ``rospy.init_node``."""

    def __init__(self) -> None:
        rospy = import_rospy()
        # ROS is no dependency of frontier4d: its packages come from the ROS install (import_rospy finds
        # Debian's), so they are imported when the node starts, never when frontier4d is
        import actionlib
        import tf2_ros
        from geometry_msgs.msg import TransformStamped
        from move_base_msgs.msg import MoveBaseAction, MoveBaseFeedback
        from nav_msgs.msg import OccupancyGrid, Odometry
        from std_msgs.msg import String

        self._rospy = rospy
        self._msgs = {
            "grid": OccupancyGrid,
            "odom": Odometry,
            "tf": TransformStamped,
            "str": String,
            "feedback": MoveBaseFeedback,
        }
        start = rospy.get_param("~start_pose", "")
        start_pose = tuple(float(v) for v in start.split(",")) if start else None
        self.robot = SimRobot(
            rospy.get_param("~map", "generated:3:small"),
            seed=int(rospy.get_param("~seed", 0)),
            start_pose=start_pose,
            offset_xy=(float(rospy.get_param("~offset_x", 0.0)), float(rospy.get_param("~offset_y", 0.0))),
        )
        self.step_period_s = float(rospy.get_param("~step_period", 0.1))
        self.base_frame = str(rospy.get_param("~base_frame", "base_link"))
        self.map_resolution_m = float(rospy.get_param("~map_resolution", ROS_RESOLUTION_M))
        self._map_period_s = 1.0 / float(rospy.get_param("~map_rate", 2.0))
        self._lock = threading.Lock()
        self._published_at_step = -1
        self._map_pub = rospy.Publisher("map", OccupancyGrid, queue_size=1, latch=True)
        self._odom_pub = rospy.Publisher("odom", Odometry, queue_size=10)
        self._stats_pub = rospy.Publisher("~stats", String, queue_size=10, latch=True)
        self._tf = tf2_ros.TransformBroadcaster()
        self._static_tf = tf2_ros.StaticTransformBroadcaster()
        self._static_tf.sendTransform(self._transform("map", "odom", self.robot.start_pose))
        self._publish_state()
        self._publish_map()
        self._server = actionlib.SimpleActionServer(
            "move_base", MoveBaseAction, self._execute, auto_start=False
        )
        self._server.start()
        self._timer = rospy.Timer(rospy.Duration(self._map_period_s), self._on_timer)
        rospy.loginfo(f"frontier4d sim robot on {self.robot.sim.map_name}, start {self.robot.start_pose}")

    def _transform(self, parent: str, child: str, pose: tuple[float, float, float]) -> Any:

        t = self._msgs["tf"]()
        t.header.stamp = self._rospy.Time.now()
        t.header.frame_id, t.child_frame_id = parent, child
        fill_pose(t, *pose)
        return t

    def _odom_pose(self) -> tuple[float, float, float]:
        """The robot's pose in the odom frame (odom = the start pose in the map frame)."""
        x0, y0, th0 = self.robot.start_pose
        x, y, th = self.robot.pose()
        c, s = math.cos(th0), math.sin(th0)
        dx, dy = x - x0, y - y0
        return c * dx + s * dy, -s * dx + c * dy, wrap_angle(th - th0)

    def _publish_state(self) -> None:

        with self._lock:
            pose = self._odom_pose()
            stats = self.robot.stats()
        self._tf.sendTransform(self._transform("odom", self.base_frame, pose))
        odom = self._msgs["odom"]()
        odom.header.stamp = self._rospy.Time.now()
        odom.header.frame_id, odom.child_frame_id = "odom", self.base_frame
        fill_pose(odom, *pose)
        self._odom_pub.publish(odom)
        self._stats_pub.publish(self._msgs["str"](data=json.dumps(stats, sort_keys=True)))

    def _publish_map(self) -> None:

        with self._lock:
            if self.robot.sim.steps == self._published_at_step:
                return
            self._published_at_step = self.robot.sim.steps
            snap = self.robot.occupancy(self.map_resolution_m)
        msg = self._msgs["grid"]()
        msg.header.stamp = self._rospy.Time.now()
        msg.header.frame_id = "map"
        msg.info.map_load_time = msg.header.stamp
        # genpy's numpy serialisation calls ndarray.tostring, gone in NumPy 2: send a list
        fill_occupancy_grid(msg, snap.grid, snap.resolution_m, snap.origin, data_as="list")
        self._map_pub.publish(msg)

    def _on_timer(self, _event: Any) -> None:
        self._publish_map()
        self._publish_state()

    def _execute(self, action_goal: Any) -> None:

        rospy = self._rospy
        frame = action_goal.target_pose.header.frame_id.lstrip("/")
        if frame != "map":
            self._server.set_aborted(text=f"goals must be in frame 'map', got {frame!r}")
            return
        try:
            goal = pose_from_msg(action_goal.target_pose)
        except Frontier4DError as exc:
            self._server.set_aborted(text=str(exc))
            return

        feedback = self._msgs["feedback"]()
        feedback.base_position.header.frame_id = "map"

        def step() -> None:
            self._publish_state()
            feedback.base_position.header.stamp = rospy.Time.now()
            with self._lock:
                fill_pose(feedback.base_position, *self.robot.pose())
            self._server.publish_feedback(feedback)  # move_base's: where the robot is
            rospy.sleep(self.step_period_s)

        ok, reason = self.robot.drive(
            goal,
            preempted=lambda: self._server.is_preempt_requested() or rospy.is_shutdown(),
            on_step=step,
            lock=self._lock,
        )
        self._publish_state()
        self._publish_map()
        if reason == "preempted":
            self._server.set_preempted(text=reason)
        elif ok:
            self._server.set_succeeded(text=reason)
        else:
            self._server.set_aborted(text=reason)


def main(argv: list[str] | None = None) -> int:
    """Start the node (``rospy.init_node("sim_robot")``) and spin; 2 with one logged line on a bad map or
    parameter."""
    try:
        rospy = import_rospy()
    except ImportError as exc:
        print(f"frontier4d: error: {exc}", file=sys.stderr)
        return 2
    rospy.init_node("sim_robot", argv=sys.argv if argv is None else argv)
    try:
        Ros1SimRobot()
    except (Frontier4DError, ValueError) as exc:
        rospy.logfatal(f"frontier4d sim robot: {exc}")
        return 2
    rospy.spin()
    return 0


if __name__ == "__main__":
    sys.exit(main())

__all__ = ["MOVE_BASE_NAV", "Ros1SimRobot", "SimRobot", "explore_in_process", "main"]
