"""Exploration on a robot: the next goal from a live SLAM map with any policy, no ROS needed.

:class:`Explorer` (:mod:`frontier4d.robot.explorer`; its settings and answers in
:mod:`frontier4d.robot.explorerconfig`, one update's map and goal checks in
:mod:`frontier4d.robot.mapview`) is the plain-Python API; ``frontier4d next-goal``
and ``frontier4d replay`` (:mod:`frontier4d.cli.next_goal`, :mod:`frontier4d.cli.replay`) run it on a
ROS map file and on a recorded bag; the ROS nodes (:mod:`frontier4d.robot.ros`) are thin adapters over it.
"""

from frontier4d.robot.explorer import Explorer
from frontier4d.robot.explorerconfig import (
    REASONS,
    UNSUPPORTED_POLICIES,
    ExplorerConfig,
    GoalResult,
    robot_policies,
)
from frontier4d.robot.messages import OccupancyGridMsgLike, grid_from_msg, quaternion_yaw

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
