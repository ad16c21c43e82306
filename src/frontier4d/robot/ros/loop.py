"""The explorer node's logic, free of ROS: what the ROS 1 and ROS 2 nodes call on each event.

A node holds one :class:`ExploreController` and forwards to it: each map message
(:meth:`~ExploreController.on_map`), each planning tick at ``planner_frequency`` with the robot's pose
from tf (:meth:`~ExploreController.tick`, which answers the :class:`Command` s to send to the navigation
stack), each navigation result (:meth:`~ExploreController.on_goal_result`) and pause / resume
(:meth:`~ExploreController.set_paused`). :meth:`~ExploreController.status` is the status topic's JSON.

What a tick does (explore_lite's loop, with :class:`frontier4d.robot.Explorer` choosing the goal):

* paused, no map yet, or no pose (tf missing): nothing (state ``paused`` / ``waiting_for_map`` /
  ``waiting_for_pose``);
* :meth:`Explorer.update` on the latest good map; a frontier4d error (pose outside the map or in an
  obstacle, a bad map) is logged, the state is ``error`` and the node waits for the next map or pose;
* a goal other than the one being driven to (farther than ``same_goal_m``) is sent (the navigation stack
  preempts the old one); the same goal is kept while the robot gets closer to it: if its distance to the
  goal has not shrunk by ``progress_min_m`` within ``progress_timeout_s``, the goal is blacklisted
  (:meth:`Explorer.report_failure`) and cancelled, as an aborted goal is;
* done: state ``returning`` while driving back to the start (``return_to_init``), then ``done``. The
  node keeps updating while done, so a frontier that appears later (a door opened, a map correction)
  is explored too.

A map that is not an OccupancyGrid, or whose data does not match its size, is logged and dropped: the
controller keeps the previous good map and waits for the next one.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any

from frontier4d.config import EnvConfig
from frontier4d.errors import ConfigError, Frontier4DError
from frontier4d.robot import Explorer, ExplorerConfig, GoalResult
from frontier4d.robot.ros.convert import map_from_msg

STATES = (
    "waiting_for_navigation",
    "waiting_for_map",
    "waiting_for_pose",
    "exploring",
    "returning",
    "done",
    "paused",
    "error",
)
""":meth:`ExploreController.status` ``state`` values."""

#: Goal states a navigation stack reports (actionlib / Nav2 share the meaning).
SUCCEEDED, ABORTED, CANCELED = "succeeded", "aborted", "canceled"


@dataclass(frozen=True)
class NodeParams:
    """The explorer node's parameters. ROS names (explore_lite's where it has one) in each docstring."""

    policy: str = "stour"
    """``policy``: any policy :func:`frontier4d.robot.robot_policies` lists."""
    policy_options: dict[str, Any] = field(default_factory=dict)
    """``policy_options``: the policy's keyword options, a JSON object (e.g. ``{"checkpoint": "runs/x"}``)."""
    planner_frequency_hz: float = 1.0
    """``planner_frequency`` (Hz): how often a goal is chosen (explore_lite's default is 0.33)."""
    progress_timeout_s: float = 30.0
    """``progress_timeout`` (s): a goal the robot got no closer to for this long is blacklisted."""
    progress_min_m: float = 0.1
    """``progress_min_m``: how much closer to the goal counts as progress."""
    min_frontier_size_m: float = 0.5
    """``min_frontier_size`` (m): shorter frontier groups are ignored (explore_lite's unit and default)."""
    return_to_init: bool = False
    """``return_to_init``: when done, drive back to the first pose seen."""
    real_map: bool = False
    """``real_map``: build the state with ``EnvConfig.real_map()``'s frontier rules (frontier groups under
    8 cells and wall slivers of real SLAM maps are no frontier); false: the paper's frontier set."""
    replan_area_m2: float = 1.0
    """``replan_area_m2``: choose a new goal once this much new area became known since the current one
    was chosen (the paper's stop rule; larger: fewer preempted goals)."""
    robot_base_frame: str = "base_link"
    """``robot_base_frame``: the robot's tf frame."""
    global_frame: str = "map"
    """``global_frame``: the map's tf frame (goals are sent in it); a map in another frame is refused."""
    map_topic: str = "map"
    """``costmap_topic``: the nav_msgs/OccupancyGrid topic (a SLAM map or a global costmap)."""
    robot_radius_m: float = 0.15
    """``robot_radius_m``: the robot's radius (goal clearance, C-space)."""
    laser_range_m: float = 2.0
    """``laser_range_m``: the sensor range the policy assumes."""
    laser_fov_deg: float = 180.0
    """``laser_fov_deg``: the sensor field of view the policy assumes."""
    same_goal_m: float = 0.01
    """``same_goal_m``: a chosen goal this close to the active one is the same goal (not resent)."""

    def validate(self) -> NodeParams:
        """``self``, or one ConfigError naming the parameter."""
        for name in ("planner_frequency_hz", "progress_timeout_s", "progress_min_m", "same_goal_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ConfigError(f"parameter {name} must be a finite number > 0, got {v!r}")
        for name in ("robot_base_frame", "global_frame", "map_topic", "policy"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ConfigError(f"parameter {name} must be a non-empty string, got {getattr(self, name)!r}")
        if not isinstance(self.policy_options, dict):
            raise ConfigError(f"parameter policy_options must be a JSON object, got {self.policy_options!r}")
        return self

    def explorer_config(self) -> ExplorerConfig:
        """The :class:`ExplorerConfig` these parameters describe."""
        return ExplorerConfig(
            policy=self.policy,
            policy_kwargs=dict(self.policy_options),
            robot_radius_m=float(self.robot_radius_m),
            laser_range_m=float(self.laser_range_m),
            laser_fov_deg=float(self.laser_fov_deg),
            min_frontier_size_m=float(self.min_frontier_size_m),
            return_to_init=bool(self.return_to_init),
            replan_area_m2=float(self.replan_area_m2),
            state=EnvConfig.real_map().state if self.real_map else None,
        )


#: (ROS parameter name, NodeParams field): the names both nodes read (``~name`` in ROS 1).
ROS_PARAMETERS: tuple[tuple[str, str], ...] = (
    ("policy", "policy"),
    ("policy_options", "policy_options"),
    ("planner_frequency", "planner_frequency_hz"),
    ("progress_timeout", "progress_timeout_s"),
    ("progress_min_m", "progress_min_m"),
    ("min_frontier_size", "min_frontier_size_m"),
    ("return_to_init", "return_to_init"),
    ("replan_area_m2", "replan_area_m2"),
    ("real_map", "real_map"),
    ("robot_base_frame", "robot_base_frame"),
    ("global_frame", "global_frame"),
    ("costmap_topic", "map_topic"),
    ("robot_radius_m", "robot_radius_m"),
    ("laser_range_m", "laser_range_m"),
    ("laser_fov_deg", "laser_fov_deg"),
    ("same_goal_m", "same_goal_m"),
)


def params_from(get: Callable[[str, Any], Any]) -> NodeParams:
    """:class:`NodeParams` read through ``get(ros_name, default)`` (``rospy.get_param("~" + name, d)``
    or an rclpy node's declared parameters); ``policy_options`` may be a JSON string or a dict; ints are
    accepted where a float is expected. One ConfigError names a bad parameter."""
    defaults = NodeParams()
    types = {f.name: type(getattr(defaults, f.name)) for f in fields(NodeParams)}
    values: dict[str, Any] = {}
    for ros_name, name in ROS_PARAMETERS:
        v = get(ros_name, getattr(defaults, name))
        if name == "policy_options" and isinstance(v, str):
            try:
                v = json.loads(v) if v.strip() else {}
            except json.JSONDecodeError as exc:
                raise ConfigError(f"parameter policy_options is not JSON: {exc}") from None
        want = types[name]
        if want is float and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if want is not dict and not isinstance(v, want):
            raise ConfigError(f"parameter {ros_name} must be a {want.__name__}, got {v!r}")
        values[name] = v
    return NodeParams(**values).validate()


@dataclass(frozen=True)
class Command:
    """What a tick asks of the navigation stack: ``"send"`` the ``goal`` ``(x, y, yaw)`` (map frame)
    or ``"cancel"`` the active one."""

    kind: str
    goal: tuple[float, float, float] | None = None


class ExploreController:
    """The explorer node's state between ROS callbacks (module docstring).

    Args:
        explorer: the :class:`Explorer` choosing goals.
        params: the node's parameters.
        log_error: where errors go (``rospy.logerr``, an rclpy logger's ``error``); the same message is
            repeated at most every ``log_repeat_s`` seconds.
        clock: seconds, for the log throttle only (ticks get their time as an argument).
    """

    def __init__(
        self,
        explorer: Explorer,
        params: NodeParams,
        log_error: Callable[[str], None],
        *,
        log_repeat_s: float = 10.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.explorer = explorer
        self.params = params.validate()
        self._log_error = log_error
        self._log_repeat_s = log_repeat_s
        self._clock = clock
        self._last_logged: tuple[str, float] | None = None
        self.map: tuple[Any, float, tuple[float, float, float]] | None = None
        self.map_frame: str | None = None
        self.maps_received = 0
        self.map_errors = 0
        self.paused = False
        self.state = "waiting_for_map"
        self.reason = ""
        self.last_error = ""
        self.active: tuple[float, float, float] | None = None
        self.active_reason = ""
        self._best_dist = math.inf
        self._progress_at = 0.0
        self.goals_sent = 0
        self.goals_failed = 0
        self.goals_succeeded = 0
        self.last_result: GoalResult | None = None

    # ------------------------------------------------------------------ events
    def error(self, message: str) -> None:
        """Log ``message`` (throttled) and remember it as the status's ``last_error``."""
        self.last_error = message
        now = self._clock()
        last = self._last_logged
        if last is None or last[0] != message or now - last[1] >= self._log_repeat_s:
            self._last_logged = (message, now)
            self._log_error(message)

    def on_map(self, msg: Any, frame_id: str | None = None) -> bool:
        """Keep ``msg`` (a ``nav_msgs/OccupancyGrid``) as the current map; a bad one is logged and dropped
        (the previous good map stays). ``frame_id`` (the header's) must be ``global_frame`` when given."""
        try:
            if frame_id is not None and frame_id.lstrip("/") != self.params.global_frame.lstrip("/"):
                raise ConfigError(
                    f"map in frame {frame_id!r}, but global_frame is {self.params.global_frame!r}; set "
                    "the global_frame parameter to the map's frame"
                )
            grid = map_from_msg(msg)
        except Frontier4DError as exc:
            self.reject_map(str(exc))
            return False
        self.maps_received += 1
        self.map = grid
        return True

    def reject_map(self, reason: str) -> None:
        """Count and log a map message the node could not use (``reason``: why); the last good map stays."""
        self.maps_received += 1
        self.map_errors += 1
        self.error(f"map message ignored: {reason}")

    def set_paused(self, paused: bool) -> list[Command]:
        """Pause (cancel the active goal; no goal is sent until resumed) or resume."""
        self.paused = bool(paused)
        if self.paused:
            self.state = "paused"
            return self._drop_active()
        if self.state == "paused":
            self.state = "exploring"
        return []

    def on_goal_result(self, goal: tuple[float, float, float] | None, outcome: str, text: str = "") -> None:
        """The navigation stack's verdict on ``goal`` (``SUCCEEDED`` / ``ABORTED`` / ``CANCELED``). A result
        for another goal than the active one (an older, preempted goal) is ignored. An aborted frontier
        goal is blacklisted."""
        if goal is None or self.active is None or not self._same(goal, self.active):
            return
        if outcome == SUCCEEDED:
            self.goals_succeeded += 1
        elif outcome == ABORTED:
            self._fail(f"navigation aborted the goal ({self.active[0]:.2f}, {self.active[1]:.2f}): {text}")
        self.active = None

    def tick(self, now_s: float, pose: tuple[float, float, float] | None) -> list[Command]:
        """One planning step at time ``now_s`` (seconds) with the robot's map-frame ``pose`` (None: tf has
        no transform); the commands to send (module docstring)."""
        if self.paused:
            self.state = "paused"
            return []
        if self.map is None:
            self.state = "waiting_for_map"
            return []
        if pose is None:
            self.state = "waiting_for_pose"
            return []
        grid, res, origin = self.map
        try:
            result = self.explorer.update(grid, res, origin, pose)
        except Frontier4DError as exc:
            self.state = "error"
            self.reason = str(exc)
            self.error(f"no goal this time: {exc}")
            return []
        self.last_result = result
        self.reason = result.reason
        if result.goal is None:
            self.state = "done"
            return self._drop_active()
        self.state = "returning" if result.done else "exploring"
        goal = tuple(float(v) for v in result.goal)
        dist = math.hypot(pose[0] - goal[0], pose[1] - goal[1])
        if self.active is not None and self._same(goal, self.active):
            if dist < self._best_dist - self.params.progress_min_m:
                self._best_dist, self._progress_at = dist, now_s
            elif now_s - self._progress_at > self.params.progress_timeout_s:
                self._fail(
                    f"no progress towards the goal ({goal[0]:.2f}, {goal[1]:.2f}) for "
                    f"{self.params.progress_timeout_s:g} s"
                )
                return self._drop_active()
            return []
        self.active, self.active_reason = goal, result.reason
        self._best_dist, self._progress_at = dist, now_s
        self.goals_sent += 1
        return [Command("send", goal)]

    # ------------------------------------------------------------------ status
    def status(self) -> dict[str, Any]:
        """The status topic's content (JSON-able): ``state``, ``reason``, ``goal`` ``{"x", "y", "yaw"}`` or
        None, ``explored_area_m2``, ``n_frontier_cells``, the goal / map counters, ``last_error``."""
        r = self.last_result
        goal = None if self.active is None else dict(zip(("x", "y", "yaw"), self.active, strict=True))
        return {
            "state": self.state,
            "reason": self.reason,
            "goal": goal,
            "policy": self.params.policy,
            "explored_area_m2": None if r is None else float(r.explored_area_m2),
            "n_frontier_cells": None if r is None else int(r.n_frontier_cells),
            "compute_ms": None if r is None else float(r.compute_ms),
            "goals_sent": self.goals_sent,
            "goals_succeeded": self.goals_succeeded,
            "goals_failed": self.goals_failed,
            "maps_received": self.maps_received,
            "map_errors": self.map_errors,
            "last_error": self.last_error,
        }

    def status_json(self) -> str:
        """:meth:`status` as one JSON line."""
        return json.dumps(self.status(), sort_keys=True)

    # ------------------------------------------------------------------ internals
    def _same(self, a: tuple[float, ...], b: tuple[float, ...]) -> bool:
        return math.hypot(a[0] - b[0], a[1] - b[1]) <= self.params.same_goal_m

    def _fail(self, message: str) -> None:
        self.goals_failed += 1
        self.error(message)
        if self.active is not None and self.active_reason != "return_to_init":
            self.explorer.report_failure(self.active[:2])

    def _drop_active(self) -> list[Command]:
        if self.active is None:
            return []
        self.active = None
        return [Command("cancel")]
