"""Carrying out one frontier decision on the simulator (paper Sec. V-A, III-A).

Path tracking as in the paper: "moving to the nearest unvisited path point p_near, and replanning the path
if the distance between the robot and p_near is larger than a fixed threshold". The robot only has the
HouseExpo primitives (``forward`` = ``linear_step_m``, ``rotate(+-1)`` = ``angular_step_deg``), and one
forward step (0.3 m) spans ~5 cells of 1/16 m, so it aims at a *look-ahead* point instead of p_near:

1. ``p_near`` = the path point nearest to the robot among those not yet passed; every point before it
   counts as visited. If the robot is farther than ``NavConfig.replan_distance_m`` from ``p_near``, or a
   forward move was refused, A* (:func:`~frontier4d.planning.astar.astar`) replans from the robot's cell
   on the current belief map.
2. The look-ahead point is the first path point at least one linear step (along the path) beyond
   ``p_near`` (the goal if the path is shorter). Since headings are quantised, the heading the robot will
   end up with is predicted (rotations stop once the error is at most ``max(heading_tolerance_deg,
   angular_step_deg / 2)``, so turning never oscillates) and the swept segment of the forward step is
   checked against the belief C-space (belief-FREE cells with no belief-OCCUPIED cell within the robot
   radius; unknown cells count as blocked). If it is not clear, nearer path points are tried, then
   farther ones (up to two steps ahead); if none is clear, the quantised heading whose step ends closest
   to the look-ahead point among the clear ones is used, and if there is no clear heading at all the
   robot heads for the look-ahead point anyway (the simulator refuses a colliding move).
3. Rotate (``sim.rotate(+1 | -1)``, towards the target bearing) while the heading error is above the
   tolerance, else ``sim.forward()``. After a refused move the robot replans; after
   ``MAX_CONSECUTIVE_COLLISIONS`` refused moves in a row, or more rotations in a row than a full turn plus
   two (the target keeps switching sides), or when the robot comes back to exactly the same pose (to
   1e-6 m / rad) for the ``MAX_POSE_REVISITS``-th time while the belief map has not changed (a
   deterministic tracker on an unchanged map then repeats the same cycle forever, e.g. shuttling in front
   of a passage its 0.3 m / 15-degree steps cannot thread), the decision ends as ``"stuck"``.
4. **Lattice escape** (``NavConfig.lattice_escape``, off by default: the paper's tracker). Where rule 3
   would end the decision ``"stuck"``, the tracker first searches the robot's motion lattice (the poses
   its forward steps and quantised headings reach from where it stands, deduplicated to
   :data:`ESCAPE_QUANTUM_M`) best-first for a command sequence whose every forward step is clear on the
   belief C-space and which ends at least :data:`ESCAPE_GAIN_STEPS` forward steps nearer the goal (the
   geodesic distance on the walkable belief map) or within the goal tolerance. A C-space channel one or
   two cells wide (a gap exactly the robot's width, which real SLAM maps have between furniture) is
   passable only from a few lateral offsets and headings, which the look-ahead rule never lines up;
   the search finds them. The sequence is carried out command by command (the decision's end rules
   still apply after each); a refused move, or no sequence within :data:`ESCAPE_MAX_NODES` lattice
   poses and :data:`ESCAPE_RADIUS_M` of the robot, ends the decision ``"stuck"`` as before. At most
   :data:`MAX_ESCAPES` escapes per decision.

A decision ends (``DecisionResult.reason``), checked after every primitive command, when:
``"explored"`` — ``sim.explored_ratio() >= explored_goal``; ``"reached"`` — the robot centre is within
``goal_tolerance_m`` of the goal cell centre; ``"not_frontier"`` — the goal's 3x3 belief neighbourhood has
no UNKNOWN cell left; ``"map_changed"`` — the paper's stop rule: at least ``map_change_stop_m2`` of new
area became known since the decision began; ``"max_steps"`` — ``max_steps_per_decision`` commands issued;
``"unreachable"`` — replanning found no path; ``"stuck"`` — see above. If the goal is already within the
tolerance when the decision starts, the robot only turns to face it (scanning that way) and the decision
ends as ``"reached"`` (possibly after 0 commands).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from frontier4d.config import NavConfig, StateConfig
from frontier4d.errors import ActionError, ConfigError, PoseError
from frontier4d.grid import UNKNOWN, mask_bbox, wrap_angle
from frontier4d.mapping.dijkstra import modified_dijkstra
from frontier4d.mapping.walkable import walkable_map
from frontier4d.planning.astar import astar
from frontier4d.planning.lattice import (
    ESCAPE_GAIN_STEPS,
    ESCAPE_MAX_NODES,
    ESCAPE_QUANTUM_M,
    ESCAPE_RADIUS_M,
    MAX_ESCAPES,
    lattice_escape,
)
from frontier4d.sim.raycast import segment_blocked_numba

#: Refused forward moves in a row after which a decision gives up (``reason == "stuck"``).
MAX_CONSECUTIVE_COLLISIONS: int = 4

#: Visits of one exact pose, with no belief change in between, after which a decision is ``"stuck"``.
MAX_POSE_REVISITS: int = 3

REASONS = ("explored", "reached", "not_frontier", "map_changed", "max_steps", "unreachable", "stuck")


@dataclass
class DecisionResult:
    """What one decision did.

    Attributes:
        reason: why it ended (one of :data:`REASONS`, see the module docstring).
        steps: primitive commands issued.
        collisions: forward moves the simulator refused.
        path_length_m: path length added (executed forward moves).
        new_known_cells: cells that became known (sum of ``StepResult.new_known_cells``).
        commands: the commands in order: ``"F"`` = forward, ``"+"`` = rotate(+1), ``"-"`` = rotate(-1).
        replans: A* replans during the decision (the initial plan, when no path was given, included).
        goal_rc: the goal cell.
        final_rc: the robot's cell at the end.
    """

    reason: str
    steps: int
    collisions: int
    path_length_m: float
    new_known_cells: int
    commands: list[str] = field(default_factory=list)
    replans: int = 0
    goal_rc: tuple[int, int] = (0, 0)
    final_rc: tuple[int, int] = (0, 0)


def _predict_heading(theta: float, bearing: float, tol: float, step: float) -> tuple[float, int]:
    """Heading after the rotate-until-aligned loop, and the first rotation's direction (0 = none)."""
    err = wrap_angle(bearing - theta)
    first = 0
    heading = theta
    for _ in range(int(math.ceil(math.pi / step)) + 2):
        if abs(err) <= tol:
            break
        d = 1 if err > 0 else -1
        if first == 0:
            first = d
        heading = wrap_angle(heading + d * step)
        err = wrap_angle(bearing - heading)
    return heading, first


class _Tracker:
    """State of one decision (kept small and explicit; see the module docstring for the rules)."""

    def __init__(
        self,
        sim: Any,
        goal_rc: tuple[int, int],
        nav: NavConfig,
        state_cfg: StateConfig,
        robot_radius_m: float,
        max_start_offset_cells: int,
    ) -> None:
        self.sim = sim
        self.goal_rc = goal_rc
        self.nav = nav
        self.res = float(sim.resolution_m)
        cfg = sim.config
        self.step_m = float(cfg.linear_step_m)
        self.ang = math.radians(float(cfg.angular_step_deg))
        self.tol = max(math.radians(nav.heading_tolerance_deg), 0.5 * self.ang + 1e-9)
        self.radius_cells = robot_radius_m / self.res
        self.plan_radius_cells = self.radius_cells if state_cfg.inflate_obstacles else 0.0
        self.max_start_offset_cells = max_start_offset_cells
        self.goal_xy = np.array([(goal_rc[1] + 0.5) * self.res, (goal_rc[0] + 0.5) * self.res])
        self.safety_blocked: np.ndarray | None = None
        # the bounding box (r0, r1, c0, c1) of the robot cells scanned from since the last safety refresh
        self.scanned: tuple[int, int, int, int] | None = None
        # how far (cells, Chebyshev) a scan may change the belief around the robot's cell
        self.scan_reach = int(math.ceil(float(cfg.laser_range_m) / self.res)) + 3
        self.path_xy = np.zeros((0, 2))
        self.arc = np.zeros(0)
        self.idx = 0
        self.replans = 0
        # headings whose forward move the simulator refused at the current pose (cleared once it moves)
        self.refused: list[float] = []
        self.refused_at: tuple[float, float] | None = None

    # -------------------------------------------------------------- maps and plans
    def refresh_safety(self) -> None:
        """The swept-path check's obstacle grid: 1 where the belief C-space is not walkable.

        Bit for bit ``~walkable_map(belief)``, without a pass over the whole grid: the first refresh
        computes the walkable cells on the bounding box of the known cells (outside it nothing is
        free), the later ones only where the scans since the last refresh can have changed the belief
        (:meth:`note_scan`), which is all a cell's walkability depends on."""
        b = self.sim.belief
        if self.safety_blocked is None:
            self.safety_blocked = np.ones(b.shape, dtype=np.uint8)
            box = mask_bbox(b != UNKNOWN)
        elif self.scanned is None:
            return
        else:
            reach = self.scan_reach
            r0, r1, c0, c1 = self.scanned
            box = (
                max(r0 - reach, 0),
                min(r1 + reach, b.shape[0]),
                max(c0 - reach, 0),
                min(c1 + reach, b.shape[1]),
            )
        self.scanned = None
        if box is None:
            return
        r0, r1, c0, c1 = box
        pad = int(math.ceil(self.radius_cells)) + 1
        p0, p1 = max(r0 - pad, 0), min(r1 + pad, b.shape[0])
        q0, q1 = max(c0 - pad, 0), min(c1 + pad, b.shape[1])
        walk = walkable_map(np.ascontiguousarray(b[p0:p1, q0:q1]), self.radius_cells)
        self.safety_blocked[r0:r1, c0:c1] = ~walk[r0 - p0 : r1 - p0, c0 - q0 : c1 - q0]

    def note_scan(self) -> None:
        """Record that the simulator scanned (changing the belief) from the robot's current cell."""
        r, c = self.sim.robot_cell
        if self.scanned is None:
            self.scanned = (r, r + 1, c, c + 1)
        else:
            r0, r1, c0, c1 = self.scanned
            self.scanned = (min(r0, r), max(r1, r + 1), min(c0, c), max(c1, c + 1))

    def set_path(self, path: np.ndarray) -> None:
        p = np.asarray(path, dtype=np.float64)
        self.path_xy = np.stack([(p[:, 1] + 0.5) * self.res, (p[:, 0] + 0.5) * self.res], axis=1)
        seg = np.linalg.norm(np.diff(self.path_xy, axis=0), axis=1)
        self.arc = np.concatenate([[0.0], np.cumsum(seg)])
        self.idx = 0

    def replan(self) -> bool:
        self.replans += 1
        walk = walkable_map(self.sim.belief, self.plan_radius_cells)
        try:
            path, _ = astar(walk, self.sim.robot_cell, self.goal_rc, self.max_start_offset_cells)
        except PoseError:
            return False
        if path is None:
            return False
        self.set_path(path)
        return True

    # -------------------------------------------------------------- geometry
    def pos(self) -> np.ndarray:
        x, y, _ = self.sim.pose
        return np.array([x, y], dtype=np.float64)

    def goal_distance(self) -> float:
        return float(np.linalg.norm(self.pos() - self.goal_xy))

    def goal_is_frontier(self) -> bool:
        b = self.sim.belief
        r, c = self.goal_rc
        return bool((b[max(0, r - 1) : r + 2, max(0, c - 1) : c + 2] == UNKNOWN).any())

    def clear(self, x: float, y: float, heading: float) -> bool:

        if self.refused_at == (x, y) and any(abs(wrap_angle(heading - r)) < 1e-6 for r in self.refused):
            return False
        inv = 1.0 / self.res
        return not segment_blocked_numba(
            self.safety_blocked, x * inv, y * inv, math.cos(heading), math.sin(heading), self.step_m * inv
        )

    def nearest_unvisited(self) -> float:
        """Advance ``idx`` to p_near; returns the robot's distance to it."""
        d = np.linalg.norm(self.path_xy[self.idx :] - self.pos(), axis=1)
        j = int(np.argmin(d))
        self.idx += j
        return float(d[j])

    def choose_bearing(self) -> float:
        """Bearing of the target for the next command (module docstring, rule 2)."""
        x, y, theta = self.sim.pose
        n = self.path_xy.shape[0]
        s0 = self.arc[self.idx]
        ahead = int(np.searchsorted(self.arc, s0 + self.step_m - 1e-9))
        ahead = min(max(ahead, self.idx + 1), n - 1) if n > 1 else 0
        far = int(np.searchsorted(self.arc, s0 + 2.0 * self.step_m, side="right")) - 1
        far = min(max(far, ahead), n - 1)
        candidates = list(range(ahead, self.idx, -1)) + list(range(ahead + 1, far + 1))
        if not candidates:
            candidates = [n - 1]
        target = self.path_xy[ahead]
        for j in candidates:
            dx, dy = self.path_xy[j, 0] - x, self.path_xy[j, 1] - y
            if math.hypot(dx, dy) < 1e-9:
                continue
            bearing = math.atan2(dy, dx)
            heading, _ = _predict_heading(theta, bearing, self.tol, self.ang)
            if self.clear(x, y, heading):
                return bearing
        # no path point is safely reachable in one step: best clear quantised heading, else straight on
        best, best_d = None, math.inf
        n_head = int(round(2 * math.pi / self.ang))
        for k in range(n_head):
            h = wrap_angle(theta + k * self.ang)
            if self.clear(x, y, h):
                ex, ey = x + self.step_m * math.cos(h), y + self.step_m * math.sin(h)
                d = math.hypot(ex - target[0], ey - target[1])
                if d < best_d - 1e-12:
                    best, best_d = h, d
        if best is not None:
            return best
        return math.atan2(target[1] - y, target[0] - x)

    def escape_commands(self) -> list[str] | None:
        """A command sequence out of a place the look-ahead rule is stuck in (module docstring, rule 4),
        or None when the lattice search finds none."""
        walk = walkable_map(self.sim.belief, self.plan_radius_cells)
        try:
            to_goal = modified_dijkstra(walk, self.goal_rc, self.max_start_offset_cells).dist
        except PoseError:
            return None
        return lattice_escape(
            to_goal,
            self.sim.pose,
            self.res,
            self.step_m,
            self.ang,
            self.goal_xy,
            self.nav.goal_tolerance_m,
            self.clear,
            self.safety_blocked,
        )


def execute_decision(
    sim: Any,
    goal_rc: tuple[int, int],
    path: np.ndarray | None = None,
    nav_cfg: NavConfig | None = None,
    state_cfg: StateConfig | None = None,
    explored_goal: float = 0.95,
    *,
    on_step: Callable[[Any], None] | None = None,
    robot_radius_m: float | None = None,
    max_start_offset_cells: int = 4,
) -> DecisionResult:
    """Drive ``sim`` towards the frontier cell ``goal_rc`` until the decision ends (module docstring).

    Args:
        sim: a reset :class:`frontier4d.sim.Simulator` (uses ``pose``, ``robot_cell``, ``belief``,
            ``resolution_m``, ``config``, ``forward()``, ``rotate()``, ``explored_ratio()``,
            ``path_length_m``, ``collisions``).
        goal_rc: goal ``(row, col)`` in the simulator's (padded) grid, normally a frontier cell.
        path: a walkable cell path to the goal (e.g. ``FrontierState.path_to``); ``None`` = plan with A*.
        nav_cfg: path-tracking settings (:class:`~frontier4d.config.NavConfig`).
        state_cfg: whether paths use the inflated C-space (``StateConfig.inflate_obstacles``).
        explored_goal: stop once the explored ratio reaches this.
        on_step: called with ``sim`` after every primitive command.
        robot_radius_m: defaults to ``sim.config.robot_radius_m``.
        max_start_offset_cells: how far A* may move a non-walkable start cell.
    """
    steps = decision_commands(
        sim,
        goal_rc,
        path,
        nav_cfg,
        state_cfg,
        explored_goal,
        robot_radius_m=robot_radius_m,
        max_start_offset_cells=max_start_offset_cells,
    )
    try:
        cmd = next(steps)
        while True:
            out = sim.forward() if cmd == "F" else sim.rotate(1 if cmd == "+" else -1)
            if on_step is not None:
                on_step(sim)
            cmd = steps.send(out)
    except StopIteration as stop:
        return stop.value


def decision_commands(
    sim: Any,
    goal_rc: tuple[int, int],
    path: np.ndarray | None = None,
    nav_cfg: NavConfig | None = None,
    state_cfg: StateConfig | None = None,
    explored_goal: float = 0.95,
    *,
    robot_radius_m: float | None = None,
    max_start_offset_cells: int = 4,
    frontier_goal: bool = True,
) -> Generator[str, Any, DecisionResult]:
    """:func:`execute_decision` one command at a time: a generator that yields each primitive command
    (``"F"`` = forward, ``"+"`` / ``"-"`` = rotate(+1 / -1)) and expects the caller to carry it out on
    ``sim`` and ``send`` back its :class:`~frontier4d.sim.StepResult`; it returns (``StopIteration.value``)
    the :class:`DecisionResult`. Driving it with ``sim.forward()`` / ``sim.rotate()`` is
    :func:`execute_decision`, bit for bit; a team of robots (:mod:`frontier4d.team`) interleaves several
    decisions, one command per robot and tick. ``sim`` needs ``pose``, ``robot_cell``, ``belief``,
    ``resolution_m``, ``config``, ``explored_ratio()``, ``path_length_m`` and ``collisions`` only.
    Arguments as :func:`execute_decision`; a bad goal or path is an ActionError at the first ``next``.
    ``frontier_goal=False``: the goal is a plain pose (a navigation stack's), never ``"not_frontier"``."""
    nav = nav_cfg if nav_cfg is not None else NavConfig()
    scfg = state_cfg if state_cfg is not None else StateConfig()
    if not isinstance(nav, NavConfig):
        raise ConfigError(f"nav_cfg must be a NavConfig, got {type(nav).__name__}")
    nav.validate()
    h, w = sim.belief.shape
    try:
        goal = (int(goal_rc[0]), int(goal_rc[1]))
    except (TypeError, ValueError, IndexError) as exc:
        raise ActionError(f"goal must be a (row, col) pair, got {goal_rc!r}") from exc
    if not (0 <= goal[0] < h and 0 <= goal[1] < w):
        raise ActionError(f"goal cell {goal} is outside the {h}x{w} grid")
    radius = float(sim.config.robot_radius_m if robot_radius_m is None else robot_radius_m)
    tr = _Tracker(sim, goal, nav, scfg, radius, max_start_offset_cells)
    res2 = tr.res * tr.res
    path_start = float(sim.path_length_m)
    coll_start = int(sim.collisions)
    commands: list[str] = []
    new_known = 0
    consecutive = 0
    turning = 0  # rotations in a row; more than a full turn plus two means the tracker is oscillating
    max_turning = int(math.ceil(2.0 * math.pi / tr.ang)) + 2
    visits: dict[tuple[float, ...], int] = {}  # poses (to 1e-6) seen since the belief last changed
    escapes = 0  # lattice escapes so far (rule 4)

    def result(reason: str) -> DecisionResult:
        return DecisionResult(
            reason=reason,
            steps=len(commands),
            collisions=int(sim.collisions) - coll_start,
            path_length_m=float(sim.path_length_m) - path_start,
            new_known_cells=new_known,
            commands=commands,
            replans=tr.replans,
            goal_rc=goal,
            final_rc=tuple(int(v) for v in sim.robot_cell),
        )

    def issue(cmd: str) -> Generator[str, Any, Any]:
        nonlocal new_known
        out = yield cmd  # the caller carries the command out on the simulator
        tr.note_scan()
        commands.append(cmd)
        new_known += int(out.new_known_cells)
        return out

    def ended() -> str | None:
        if sim.explored_ratio() >= explored_goal:
            return "explored"
        if tr.goal_distance() <= nav.goal_tolerance_m:
            return "reached"
        if frontier_goal and not tr.goal_is_frontier():
            return "not_frontier"
        if new_known * res2 >= nav.map_change_stop_m2:
            return "map_changed"
        if len(commands) >= nav.max_steps_per_decision:
            return "max_steps"
        return None

    if sim.explored_ratio() >= explored_goal:
        return result("explored")
    if tr.goal_distance() <= nav.goal_tolerance_m:
        # already there: turn to face the goal (each rotation scans), then stop
        while len(commands) < nav.max_steps_per_decision:
            x, y, theta = sim.pose
            bearing = math.atan2(tr.goal_xy[1] - y, tr.goal_xy[0] - x)
            _, first = _predict_heading(theta, bearing, tr.tol, tr.ang)
            if first == 0 or tr.goal_distance() < 1e-9:
                break
            yield from issue("+" if first > 0 else "-")
            if (frontier_goal and not tr.goal_is_frontier()) or sim.explored_ratio() >= explored_goal:
                break
        return result("reached")

    if path is None or len(path) == 0:
        if not tr.replan():
            return result("unreachable")
    else:
        p = np.asarray(path)
        if p.ndim != 2 or p.shape[1] != 2:
            raise ActionError(f"path must be an int array [L, 2] of (row, col), got shape {p.shape}")
        tr.set_path(p)
    tr.refresh_safety()

    while True:
        if tr.nearest_unvisited() > nav.replan_distance_m:
            if not tr.replan():
                return result("unreachable")
            tr.nearest_unvisited()
        x, y, theta = sim.pose
        bearing = tr.choose_bearing()
        err = wrap_angle(bearing - theta)
        replan_now = False
        if abs(err) > tr.tol:
            out = yield from issue("+" if err > 0 else "-")
            turning += 1
        else:
            turning = 0
            out = yield from issue("F")
            if out.collided:
                px, py, pth = sim.pose
                if tr.refused_at != (px, py):
                    tr.refused, tr.refused_at = [], (px, py)
                tr.refused.append(pth)
                consecutive += 1
                replan_now = True
            else:
                consecutive = 0
        if out.new_known_cells:
            tr.refresh_safety()
        reason = ended()
        if reason is not None:
            return result(reason)
        if out.new_known_cells:
            visits.clear()
        x, y, theta = sim.pose
        pose = (round(x, 6), round(y, 6), round(math.cos(theta), 6), round(math.sin(theta), 6))
        visits[pose] = visits.get(pose, 0) + 1
        if (
            consecutive >= MAX_CONSECUTIVE_COLLISIONS
            or turning > max_turning
            or visits[pose] >= MAX_POSE_REVISITS
        ):
            cmds = tr.escape_commands() if nav.lattice_escape and escapes < MAX_ESCAPES else None
            if cmds is None:
                return result("stuck")
            escapes += 1
            for cmd in cmds:
                out = yield from issue(cmd)
                if out.new_known_cells:
                    tr.refresh_safety()
                reason = ended()
                if reason is not None:
                    return result(reason)
                if out.collided:
                    return result("stuck")
            consecutive = turning = 0
            visits.clear()
            replan_now = True
        if replan_now and not tr.replan():
            return result("unreachable")


__all__ = [
    "DecisionResult",
    "ESCAPE_GAIN_STEPS",
    "ESCAPE_MAX_NODES",
    "ESCAPE_QUANTUM_M",
    "ESCAPE_RADIUS_M",
    "MAX_CONSECUTIVE_COLLISIONS",
    "MAX_ESCAPES",
    "MAX_POSE_REVISITS",
    "REASONS",
    "decision_commands",
    "execute_decision",
]
