"""The path tracker's lattice escape (:mod:`frontier4d.planning.follower`, rule 4,
``NavConfig.lattice_escape``): a best-first search over the poses the robot's own primitive commands
reach from where it stands (forward steps of ``step_m`` along the quantised headings), deduplicated to
:data:`ESCAPE_QUANTUM_M`, for a command sequence whose every forward step is clear on the belief C-space
and which ends at least :data:`ESCAPE_GAIN_STEPS` forward steps nearer the goal (geodesic) or within the
goal tolerance. It finds the lateral offsets and headings from which a C-space channel one or two cells
wide is passable, which the look-ahead rule never lines up.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable

import numpy as np

from frontier4d.grid import world_to_grid, wrap_angle
from frontier4d.sim.raycast import segment_blocked_numba

#: Lattice escapes (:mod:`frontier4d.planning.follower`, rule 4) per decision.
MAX_ESCAPES: int = 2

#: Lattice poses the escape search expands at most.
ESCAPE_MAX_NODES: int = 3000

#: Lattice positions closer than this (metres, per axis) count as one in the escape search.
ESCAPE_QUANTUM_M: float = 0.01

#: The escape search stays within this distance (metres) of the robot.
ESCAPE_RADIUS_M: float = 2.0

#: An escape ends at least this many forward steps nearer the goal (geodesic).
ESCAPE_GAIN_STEPS: float = 2.0


def lattice_escape(
    to_goal: np.ndarray,
    pose: tuple[float, float, float],
    resolution_m: float,
    step_m: float,
    angular_step_rad: float,
    goal_xy: tuple[float, float],
    goal_tolerance_m: float,
    first_step_clear: Callable[[float, float, float], bool],
    safety_blocked: np.ndarray,
) -> list[str] | None:
    """The commands (``"+"``, ``"-"``, ``"F"``) of the escape from ``pose`` (module docstring), or None
    when the search finds none within :data:`ESCAPE_MAX_NODES` poses and :data:`ESCAPE_RADIUS_M`.

    ``to_goal``: ``float [H, W]`` geodesic distance to the goal in cells on the walkable belief map
    (inf where unreachable); ``pose``: ``(x, y, theta)`` metres / radians in the simulator frame;
    ``first_step_clear(x, y, heading)``: the tracker's own check of the first forward step (it knows the
    moves the simulator refused there); ``safety_blocked``: ``bool [H, W]`` cells a forward step's swept
    segment must not cross."""
    h, w = to_goal.shape
    res, step = resolution_m, step_m
    x0, y0, theta = pose

    def dist(x: float, y: float) -> float:
        r, c = world_to_grid(x, y, res)
        return float(to_goal[r, c]) if 0 <= r < h and 0 <= c < w else math.inf

    r0, c0 = world_to_grid(x0, y0, res)
    ref = float(to_goal[max(r0 - 1, 0) : r0 + 2, max(c0 - 1, 0) : c0 + 2].min())
    if not math.isfinite(ref):
        return None
    target = ref - ESCAPE_GAIN_STEPS * step / res
    n_head = int(round(2 * math.pi / angular_step_rad))
    heads = [wrap_angle(theta + k * angular_step_rad) for k in range(n_head)]
    q = 1.0 / ESCAPE_QUANTUM_M
    # nodes: (x, y, heading index of the move that reached it, parent node)
    nodes: list[tuple[float, float, int, int]] = [(x0, y0, 0, -1)]
    seen = {(round(x0 * q), round(y0 * q))}
    heap = [(ref, 0)]
    step_cells = step / res
    while heap and len(nodes) <= ESCAPE_MAX_NODES:
        _, i = heapq.heappop(heap)
        x, y, _, _ = nodes[i]
        moves = 0
        j = i
        while nodes[j][3] >= 0:
            moves, j = moves + 1, nodes[j][3]
        for k, hk in enumerate(heads):
            if (i == 0 and not first_step_clear(x, y, hk)) or (
                i > 0
                and segment_blocked_numba(
                    safety_blocked, x / res, y / res, math.cos(hk), math.sin(hk), step_cells
                )
            ):
                continue
            nx, ny = x + step * math.cos(hk), y + step * math.sin(hk)
            key = (round(nx * q), round(ny * q))
            if key in seen or math.hypot(nx - x0, ny - y0) > ESCAPE_RADIUS_M:
                continue
            seen.add(key)
            d = dist(nx, ny)
            if not math.isfinite(d):
                continue
            nodes.append((nx, ny, k, i))
            near_goal = math.hypot(nx - goal_xy[0], ny - goal_xy[1]) <= goal_tolerance_m
            if d <= target or near_goal:
                return lattice_commands(nodes, len(nodes) - 1, n_head)
            heapq.heappush(heap, ((moves + 1) * step_cells + d, len(nodes) - 1))
    return None


def lattice_commands(nodes: list[tuple[float, float, int, int]], last: int, n_head: int) -> list[str]:
    """The rotations and forward steps that drive the lattice path ending at node ``last`` (``nodes``:
    ``(x, y, heading index of the move that reached it, parent index)``, the root's parent -1)."""
    ks: list[int] = []
    j = last
    while nodes[j][3] >= 0:
        ks.append(nodes[j][2])
        j = nodes[j][3]
    cmds: list[str] = []
    cur = 0
    for k in reversed(ks):
        turn = (k - cur) % n_head
        cmds += ["+"] * turn if turn <= n_head // 2 else ["-"] * (n_head - turn)
        cmds.append("F")
        cur = k
    return cmds


__all__ = [
    "ESCAPE_GAIN_STEPS",
    "ESCAPE_MAX_NODES",
    "ESCAPE_QUANTUM_M",
    "ESCAPE_RADIUS_M",
    "MAX_ESCAPES",
    "lattice_commands",
    "lattice_escape",
]
