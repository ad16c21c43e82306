"""Multi-robot exploration (issue 29): K robots on one map with shared or range-limited maps, team start
poses, team planners, a Gymnasium and a PettingZoo environment, and the team evaluation.
See docs/team.md."""

from frontier4d.team.env import TeamConfig, TeamExploreEnv, TeamTrace
from frontier4d.team.sim import MAX_ROBOTS, RobotView, TeamSimulator, merge_beliefs
from frontier4d.team.starts import team_start_poses, team_start_rng

__all__ = [
    "MAX_ROBOTS",
    "RobotView",
    "TeamConfig",
    "TeamExploreEnv",
    "TeamSimulator",
    "TeamTrace",
    "merge_beliefs",
    "team_start_poses",
    "team_start_rng",
]
