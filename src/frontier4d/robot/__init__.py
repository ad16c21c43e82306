"""Exploration on a robot: the next goal from a live SLAM map with any policy, no ROS needed.

:class:`Explorer` (:mod:`frontier4d.robot.explorer`) is the plain-Python API; ``frontier4d next-goal``
and ``frontier4d replay`` (:mod:`frontier4d.cli.next_goal`, :mod:`frontier4d.cli.replay`) run it on a
ROS map file and on a recorded bag; the ROS nodes (:mod:`frontier4d.robot.ros`) are thin adapters over it.
"""

from frontier4d.robot.explorer import (
    REASONS,
    UNSUPPORTED_POLICIES,
    Explorer,
    ExplorerConfig,
    GoalResult,
    OccupancyGridMsgLike,
    grid_from_msg,
    quaternion_yaw,
    robot_policies,
)

__all__ = [
    "REASONS",
    "UNSUPPORTED_POLICIES",
    "Explorer",
    "ExplorerConfig",
    "GoalResult",
    "OccupancyGridMsgLike",
    "grid_from_msg",
    "quaternion_yaw",
    "robot_policies",
]
