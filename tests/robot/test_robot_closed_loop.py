"""The robot API in a closed loop without ROS: the simulator plays the robot and its navigation stack
(:class:`frontier4d.robot.ros.sim_robot.SimRobot`: the belief as a 0.05 m OccupancyGrid with a SLAM-like
origin, and a move_base-like drive to each goal), the explorer chooses every goal from that map alone,
and a goal the robot cannot reach is reported failed."""

from __future__ import annotations

import pytest
from robot_helpers import check_goal

from frontier4d.robot import Explorer, ExplorerConfig
from frontier4d.robot.ros.sim_robot import SimRobot, explore_in_process


def explore(map_spec: str, policy: str, seed: int = 0, max_goals: int = 200, failures: list | None = None):
    robot = SimRobot(map_spec, seed=seed, offset_xy=(-8.0, -8.0))
    ex = Explorer(ExplorerConfig(policy=policy, return_to_init=True))

    def checked(r, m):
        if r.goal is not None:
            check_goal(r, m.grid, m.resolution_m, m.origin)

    results, failed = explore_in_process(robot, ex, max_goals, on_result=checked)
    if failures is not None:
        failures.extend(failed)
    return robot, results


@pytest.mark.parametrize("policy", ["greedy", "stour"])
def test_the_explorer_alone_explores_a_building_and_returns(policy):
    robot, results = explore("generated:3:small", policy)
    assert robot.sim.explored_ratio() >= 0.95
    assert results[-1].done and results[-1].goal is None
    assert "return_to_init" in [r.reason for r in results]
    x, y, _ = robot.pose()
    assert abs(x - robot.start_pose[0]) <= 0.31 and abs(y - robot.start_pose[1]) <= 0.31
    assert robot.goals_in_obstacle == 0 and robot.goals_in_unknown == 0


def test_no_goal_is_refused_by_the_robots_planner():
    """Every goal is clear by the robot's radius on the 0.05 m map and on the 1/16 m grid, where the
    simulator robot plans: none is aborted as unreachable (3 of 96 were, with the 0.05 m check alone,
    on this map and start: the two grids place obstacles up to half a cell apart)."""
    failures: list = []
    robot, results = explore("generated:3", "stour", seed=1, max_goals=150, failures=failures)
    assert robot.sim.explored_ratio() >= 0.95 and results[-1].done
    assert [why for _, why in failures] == []


def test_the_explorer_alone_explores_a_real_robot_map(data_dir):
    """The simulator on a map a real robot's SLAM wrote (its ragged walls and speckle), the explorer on
    that map resampled back to the policy's cells: the whole arena, every goal clear."""
    robot, results = explore(str(data_dir / "real_slam/wrs20-arena/map.yaml"), "greedy")
    assert robot.sim.explored_ratio() >= 0.95
    assert results[-1].done and robot.goals_in_obstacle == 0 and robot.goals_in_unknown == 0
