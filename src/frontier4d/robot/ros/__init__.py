"""ROS adapters over :class:`frontier4d.robot.Explorer`: thin nodes, the logic in plain Python.

* :mod:`~frontier4d.robot.ros.convert`: OccupancyGrid / pose message conversion (duck-typed: ROS 1, ROS 2
  and rosbags messages alike), shared by both nodes.
* :mod:`~frontier4d.robot.ros.loop`: the explorer node's logic (:class:`ExploreController`) and its
  parameters (:class:`NodeParams`, explore_lite's names), free of ROS.
* :mod:`~frontier4d.robot.ros.ros1`: the ROS 1 node (rospy, move_base's ``MoveBaseAction``), run with
  ``python -m frontier4d.robot.ros.ros1``.
* :mod:`~frontier4d.robot.ros.ros2`: the ROS 2 node (rclpy, Nav2's ``NavigateToPose``), run with
  ``python -m frontier4d.robot.ros.ros2``.
* :mod:`~frontier4d.robot.ros.sim_robot`: the simulator as a ROS 1 robot with a move_base-compatible
  action server (the closed-loop test's robot).

Nothing here imports ROS at module level: ``import frontier4d`` never needs it. The ROS modules import
rospy / rclpy when their node starts (:func:`import_rospy`).
"""

from __future__ import annotations

import sys
from pathlib import Path
from types import ModuleType

#: Where Debian / Ubuntu put ROS 1's Python packages (``apt-get install python3-rospy``).
SYSTEM_DIST_PACKAGES = Path("/usr/lib/python3/dist-packages")


def import_rospy() -> ModuleType:
    """``rospy``, reached from a virtual environment too: when it is not importable, the system's
    ``dist-packages`` folder is appended to ``sys.path`` (after the environment's own packages, so numpy
    and the rest stay the environment's). An ImportError saying how to install ROS 1 when it is absent."""
    try:
        import rospy
    except ImportError:
        if SYSTEM_DIST_PACKAGES.is_dir() and str(SYSTEM_DIST_PACKAGES) not in sys.path:
            sys.path.append(str(SYSTEM_DIST_PACKAGES))
        try:
            import rospy
        except ImportError as exc:
            raise ImportError(
                "rospy is not installed (ROS 1: `apt-get install ros-core python3-rospy python3-actionlib "
                "python3-move-base-msgs python3-nav-msgs python3-tf2-ros python3-std-srvs`, or source a ROS "
                f"1 setup.bash): {exc}"
            ) from None
    return rospy


__all__ = ["SYSTEM_DIST_PACKAGES", "import_rospy"]
