"""Navigation for one frontier decision: A* on the walkable grid and the paper's path tracking
(paper Sec. V-A)."""

from frontier4d.planning.astar import astar, path_length_cells
from frontier4d.planning.follower import REASONS, DecisionResult, decision_commands, execute_decision

__all__ = ["REASONS", "DecisionResult", "astar", "decision_commands", "execute_decision", "path_length_cells"]
