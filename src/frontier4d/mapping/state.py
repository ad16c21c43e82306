"""The state X_t: the 4D point cloud (paper Sec. III-B / IV-B, Fig. 4d).

Every contour cell of the free space reachable by the robot (Algorithm 1, :mod:`.dijkstra`) becomes a
point ``(x, y, b, d)``: ``x, y`` = the cell centre in the robot-start frame (metres, paper Fig. 1b),
``b = 1`` for a frontier cell and ``0`` for an obstacle (boundary) cell, ``d`` = the geodesic distance
(metres) from the robot to the cell without collision. Rows are ordered as the network expects
(``F_t`` then ``O_t``): all frontier points first, then all obstacle points; within each set by
increasing ``d``, ties by flat cell index (row-major), so the order is deterministic.

Optional voxel down-sampling (``StateConfig.voxel_size_m``): the grid is cut into square voxels of that
size, axis-aligned with the grid (voxel of a cell = ``floor(centre_m / voxel_size_m)`` in the grid's
metric frame); in every voxel one representative per class (frontier / obstacle) is kept: the cell with
the smallest distance (ties by flat index). ``cells`` keeps each kept point's cell, so an action (a
frontier row) always maps back to a cell of the map. Frontier groups are always counted on the full
frontier set, before down-sampling.

The search runs on a window of the grid: the bounding box of the known (not ``UNKNOWN``) cells and the
cells around the robot where a walkable start is looked for, plus a one-cell ring. Outside it no cell
is free, so no cell is walkable, and the walkable map, the search, the contour, every distance and
every parent are those of the whole grid, bit for bit (the heap compares distances only, never cell
indices). A state of a large, mostly unknown map therefore costs what its known part costs; the
whole-grid arrays (:attr:`FrontierState.walkable`, ``dist_cells``, ``parent``) are built on first use.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from frontier4d.config import StateConfig
from frontier4d.errors import ActionError, ConfigError, PoseError
from frontier4d.grid import UNKNOWN, mask_bbox
from frontier4d.mapping.dial import dial_dijkstra
from frontier4d.mapping.dijkstra import (
    DijkstraResult,
    descend_path,
    frontier_flags,
    heap_path,
    label_cells,
    modified_dijkstra,
    walk_parents,
)
from frontier4d.mapping.frontier_filter import filter_active, frontier_cells_to_drop
from frontier4d.mapping.walkable import DEFAULT_START_SEARCH_CELLS, check_belief, walkable_map


def frame_function(frame: Any) -> Callable[[np.ndarray], np.ndarray]:
    """Normalise ``frame`` to a function ``world xy (N, 2) -> start-frame xy (N, 2)``.

    Accepted: an object with ``world_to_start(xy)`` (e.g. ``frontier4d.sim.frames.Frame2D``), a callable,
    a 3x3 homogeneous matrix mapping world to start-frame coordinates, or ``None`` (identity: the world
    frame itself).
    """
    if frame is None:
        return lambda xy: np.asarray(xy, dtype=np.float64)
    fn = getattr(frame, "world_to_start", None)
    if callable(fn):
        return fn
    if callable(frame):
        return frame
    m = np.asarray(frame, dtype=np.float64)
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise ConfigError(
            "frame must have world_to_start(xy), be a callable, a finite 3x3 homogeneous "
            f"matrix or None; got {type(frame).__name__} of shape {m.shape}"
        )
    rot = m[:2, :2].copy()
    t = m[:2, 2].copy()
    return lambda xy: np.asarray(xy, dtype=np.float64) @ rot.T + t


@dataclass
class FrontierState:
    """One observation X_t and what is needed to act on it.

    Attributes:
        points: ``float32 [N, 4]`` rows ``(x, y, b, d)``: start-frame metres, frontier flag, geodesic metres;
            rows ``0 .. n_frontier-1`` are frontier points, the rest obstacle points.
        n_frontier: number of frontier rows.
        cells: ``int64 [N, 2]`` ``(row, col)`` of each point's cell.
        n_frontier_groups: number of 8-connected groups of frontier cells (on the full frontier set).
        frontier_group_of_point: ``int64 [N]`` group of each frontier row, ``-1`` for obstacle rows.
        robot_rc: the robot's cell as given.
        source_rc: the cell the search started from (``robot_rc`` unless that was not walkable).
        resolution_m: metres per cell.
        frontier_cells: ``int64 [F, 2]`` every frontier cell before down-sampling (same order rule).
        obstacle_cells: ``int64 [O, 2]`` every obstacle-set cell before down-sampling.
        frontier_groups: ``int64 [F]`` group of each row of ``frontier_cells``.
        grid_shape: ``(H, W)`` of the belief grid.
        window: ``(r0, r1, c0, c1)``, the half-open box of the grid the search ran on (module docstring);
            no cell outside it is walkable or reachable.
        walkable_window: ``bool [r1 - r0, c1 - c0]`` the walkable (C-space) map on the window.
        dist_window: ``float64`` geodesic distances in cells on the window (``inf`` = unreachable).
        parent_window: ``int64`` Dijkstra parents, flat indices of the window (-1 = source / unreachable),
            or None: :func:`build_state` leaves them to :meth:`path_to` (with ``exact_paths``) or to the
            distance field (without).
        moves_window: ``uint8`` the graph's move masks on the window
            (:func:`~frontier4d.mapping.dijkstra.move_masks`), kept when ``parent_window`` is None.
        stop_distances: how the tours (:mod:`frontier4d.planning.tours`) measure the geodesic distances
            in cells between their stops, ``cells int [K, 2]`` (window cells) -> ``float64 [K, K]``; None:
            :func:`~frontier4d.mapping.dial.distances_between` on the walkable window, exact. The robot
            explorer may set an approximation (``ExplorerConfig.coarse_tour_distances``).
        exact_paths: True for a state built with ``exact_parents=True``: :meth:`path_to` gives the paths
            of Algorithm 1's heap search (its parents), the simulator's paths.

    The whole-grid views :attr:`walkable`, :attr:`dist_cells`, :attr:`dist` and :attr:`parent` are built
    from the window on first use.
    """

    points: np.ndarray
    n_frontier: int
    cells: np.ndarray
    n_frontier_groups: int
    frontier_group_of_point: np.ndarray
    robot_rc: tuple[int, int]
    source_rc: tuple[int, int]
    resolution_m: float
    frontier_cells: np.ndarray
    obstacle_cells: np.ndarray
    frontier_groups: np.ndarray
    grid_shape: tuple[int, int]
    window: tuple[int, int, int, int]
    walkable_window: np.ndarray
    dist_window: np.ndarray
    parent_window: np.ndarray | None
    moves_window: np.ndarray | None = None
    stop_distances: Callable[[np.ndarray], np.ndarray] | None = None
    exact_paths: bool = False
    _full: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    _paths_asked: bool = field(default=False, repr=False)

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])

    @property
    def n_obstacle(self) -> int:
        return self.n_points - self.n_frontier

    @property
    def origin(self) -> np.ndarray:
        """``int64 [2]``: the grid cell ``(r0, c0)`` of the window's cell ``(0, 0)``."""
        return np.array([self.window[0], self.window[2]], dtype=np.int64)

    def _whole(self, name: str, fill: Any, window: np.ndarray) -> np.ndarray:
        if name not in self._full:
            r0, r1, c0, c1 = self.window
            out = np.full(self.grid_shape, fill, dtype=window.dtype)
            out[r0:r1, c0:c1] = window
            self._full[name] = out
        return self._full[name]

    @property
    def walkable(self) -> np.ndarray:
        """``bool [H, W]`` the walkable (C-space) map used."""
        return self._whole("walkable", False, self.walkable_window)

    @property
    def dist_cells(self) -> np.ndarray:
        """``float64 [H, W]`` geodesic distance field in cells (``inf`` = unreachable)."""
        return self._whole("dist_cells", np.inf, self.dist_window)

    @property
    def dist(self) -> np.ndarray:
        """``float64 [H, W]`` geodesic distance from the robot in metres (``inf`` = unreachable)."""
        if "dist" not in self._full:
            self._full["dist"] = self.dist_cells * self.resolution_m
        return self._full["dist"]

    def _heap_parents(self) -> np.ndarray:
        """The heap search's parents on the window (flat window indices): ``parent_window``, else that
        search run now (once)."""
        if self.parent_window is not None:
            return self.parent_window
        if "parent_window" not in self._full:
            r0, _, c0, _ = self.window
            local = (self.source_rc[0] - r0, self.source_rc[1] - c0)
            self._full["parent_window"] = modified_dijkstra(self.walkable_window, local, 0).parent
        return self._full["parent_window"]

    @property
    def parent(self) -> np.ndarray:
        """``int64 [H * W]`` Dijkstra parents (flat indices of the grid, -1 = source / unreachable): the
        heap search's, run now when the state holds none (``parent_window`` None)."""
        if "parent" not in self._full:
            r0, r1, c0, c1 = self.window
            pw = self._heap_parents().reshape(r1 - r0, c1 - c0)
            rows, cols = np.divmod(pw, c1 - c0)
            whole = np.where(pw >= 0, (rows + r0) * self.grid_shape[1] + cols + c0, -1)
            self._full["parent"] = self._whole("parent_grid", -1, whole).reshape(-1)
        return self._full["parent"]

    @property
    def reachable_cells(self) -> int:
        return int(np.isfinite(self.dist_window).sum())

    def path_to(self, row: int, col: int) -> np.ndarray:
        """Cells ``int64 [L, 2]`` of a shortest walkable path from :attr:`source_rc` (the robot cell, or the
        nearest walkable cell to it) to ``(row, col)``: with :attr:`exact_paths`, the heap search's path
        (Algorithm 1's parents; the first call runs that search only until the cell is closed,
        :func:`~frontier4d.mapping.dijkstra.heap_path`, a later one runs it whole, once); with
        ``parent_window``, read back from those parents; else down the distance field (a shortest path
        as long as the heap's)."""
        h, w = self.grid_shape
        row, col = int(row), int(col)
        if not (0 <= row < h and 0 <= col < w):
            raise ActionError(f"cell {(row, col)} is outside the {h}x{w} grid")
        r0, r1, c0, c1 = self.window
        if not (r0 <= row < r1 and c0 <= col < c1 and np.isfinite(self.dist_window[row - r0, col - c0])):
            raise ActionError(f"cell {(row, col)} is not reachable from the robot cell {self.source_rc}")
        flat = (row - r0) * (c1 - c0) + (col - c0)
        if self.parent_window is None and not self.exact_paths:
            local = descend_path(self.dist_window.reshape(-1), self.moves_window, flat, c1 - c0)
        elif self.parent_window is None and "parent_window" not in self._full and not self._paths_asked:
            self._paths_asked = True
            source = (self.source_rc[0] - r0, self.source_rc[1] - c0)
            local = heap_path(self.walkable_window, source, (row - r0, col - c0), self.moves_window)
        else:
            local = walk_parents(self._heap_parents(), flat, c1 - c0)
        return local + self.origin

    def point_path(self, index: int) -> np.ndarray:
        """:meth:`path_to` the cell of point row ``index``."""
        if not 0 <= int(index) < self.n_points:
            raise ActionError(f"point index {index} outside 0..{self.n_points - 1}")
        r, c = self.cells[int(index)]
        return self.path_to(int(r), int(c))


def _order(flat: np.ndarray, d: np.ndarray, n_cells: int) -> np.ndarray:
    """Permutation sorting cells (flat indices of a grid of ``n_cells``) by (distance ``d``, flat index).

    Contour cells come in Dijkstra closing order (non-decreasing distance), so only runs of equal
    distance need sorting by flat index: one stable sort of ``run_id * n_cells + flat`` (fast on such
    nearly sorted keys); a general lexsort otherwise.
    """
    if flat.size < 2:
        return np.arange(flat.size)
    step = d[1:] != d[:-1]
    if np.any(d[1:] < d[:-1]):
        return np.lexsort((flat, d))
    run = np.concatenate([[0], np.cumsum(step)])
    return np.argsort(run * n_cells + flat, kind="stable")


def _voxel_keep(
    flat: np.ndarray, d: np.ndarray, width: int, resolution_m: float, voxel_size_m: float
) -> np.ndarray:
    """Indices into ``flat`` of one representative per voxel: smallest distance ``d``, ties by flat index."""
    if flat.size == 0:
        return np.zeros(0, dtype=np.int64)
    rows = flat // width
    cols = flat - rows * width
    scale = resolution_m / voxel_size_m
    vr = np.floor((rows + 0.5) * scale).astype(np.int64)
    vc = np.floor((cols + 0.5) * scale).astype(np.int64)
    key = vr * (int(np.floor(width * scale)) + 2) + vc
    order = np.lexsort((flat, d, key))
    k_sorted = key[order]
    first = np.ones(order.size, dtype=bool)
    first[1:] = k_sorted[1:] != k_sorted[:-1]
    return order[first]


def search_window(
    belief: np.ndarray, robot_rc: tuple[int, int], reach_cells: int
) -> tuple[int, int, int, int]:
    """``(r0, r1, c0, c1)``: the half-open window :func:`build_state` searches (module docstring): the
    bounding box of the known cells of ``belief`` and of the cells within ``reach_cells`` of ``robot_rc``
    (Chebyshev), grown by one cell and clipped to the grid."""
    h, w = belief.shape
    r, c = int(robot_rc[0]), int(robot_rc[1])
    r0, r1, c0, c1 = r - reach_cells, r + reach_cells + 1, c - reach_cells, c + reach_cells + 1
    known = mask_bbox(belief != UNKNOWN)
    if known is not None:
        r0, r1 = min(r0, known[0]), max(r1, known[1])
        c0, c1 = min(c0, known[2]), max(c1, known[3])
    return max(r0 - 1, 0), min(r1 + 1, h), max(c0 - 1, 0), min(c1 + 1, w)


def build_state(
    belief: np.ndarray,
    robot_rc: tuple[int, int],
    frame: Any,
    resolution_m: float,
    state_cfg: StateConfig | None = None,
    robot_radius_m: float = 0.15,
    max_start_offset_cells: int = DEFAULT_START_SEARCH_CELLS,
    excluded_frontier: np.ndarray | None = None,
    blocked: np.ndarray | None = None,
    exact_parents: bool = True,
) -> FrontierState:
    """Belief map -> :class:`FrontierState` (paper Sec. IV-B): C-space map, Algorithm 1, the frontier /
    obstacle split, frontier groups and the 4D point cloud.

    Args:
        belief: ``uint8 [H, W]`` belief codes.
        robot_rc: the robot's ``(row, col)``.
        frame: world -> robot-start frame (see :func:`frame_function`).
        resolution_m: metres per cell.
        state_cfg: :class:`~frontier4d.config.StateConfig` (inflation on/off, voxel size).
        robot_radius_m: robot radius for the C-space inflation (Table 1: 0.15 m).
        max_start_offset_cells: how far to look for a walkable start if the robot cell is not walkable.
        excluded_frontier: optional ``bool [H, W]``; contour cells marked there never count as frontier
            cells (they join the obstacle set), e.g. frontiers the path tracker failed to reach.
        blocked: optional ``bool [H, W]``; cells marked there are not walkable (no path crosses them),
            e.g. a passage the robot got stuck in; the cells within ``max_start_offset_cells`` of the
            robot (Chebyshev) are never blocked, so the search always has a start.
        exact_parents: The state itself comes from the bucket-queue search either way
            (:func:`~frontier4d.mapping.dial.dial_dijkstra`, 3-4x faster than the heap: the same points,
            distances, groups and cells bit for bit, no parents). True: :meth:`FrontierState.path_to`
            gives the paths of Algorithm 1 as the heap search runs it (the simulator's paths), from that
            search run when a path is asked for (``exact_paths``). False: a shortest path of the same
            length down the distance field, not always the heap's (the robot explorer's setting: its
            navigation stack plans its own path).
    """
    cfg = state_cfg if state_cfg is not None else StateConfig()
    if not (resolution_m > 0 and np.isfinite(resolution_m)):
        raise ConfigError(f"resolution_m must be > 0, got {resolution_m!r}")
    if not (robot_radius_m >= 0 and np.isfinite(robot_radius_m)):
        raise ConfigError(f"robot_radius_m must be >= 0, got {robot_radius_m!r}")
    if cfg.voxel_size_m is not None and not (cfg.voxel_size_m > 0 and np.isfinite(cfg.voxel_size_m)):
        raise ConfigError(f"StateConfig.voxel_size_m must be > 0 or None, got {cfg.voxel_size_m!r}")
    to_start = frame_function(frame)
    b = check_belief(belief)
    h, w = b.shape
    if excluded_frontier is not None and excluded_frontier.shape != b.shape:
        raise ConfigError(f"excluded_frontier has shape {excluded_frontier.shape}, expected {b.shape}")
    if blocked is not None and blocked.shape != b.shape:
        raise ConfigError(f"blocked has shape {blocked.shape}, expected {b.shape}")
    radius_cells = float(robot_radius_m) / float(resolution_m) if cfg.inflate_obstacles else 0.0
    try:
        rr, rc = int(robot_rc[0]), int(robot_rc[1])
        inside = 0 <= rr < h and 0 <= rc < w
    except (TypeError, ValueError, IndexError):
        inside = False
    # a robot cell that is no (row, col) of the grid: the whole-grid search raises its own clear error
    r0, r1, c0, c1 = search_window(b, (rr, rc), max_start_offset_cells) if inside else (0, h, 0, w)
    walk = walkable_map(np.ascontiguousarray(b[r0:r1, c0:c1]), radius_cells)
    if blocked is not None and inside:
        block = blocked[r0:r1, c0:c1].copy()
        k = int(max_start_offset_cells)
        block[max(rr - r0 - k, 0) : rr - r0 + k + 1, max(rc - c0 - k, 0) : rc - c0 + k + 1] = False
        walk &= ~block
    try:
        # the bucket-queue search gives the heap's distances and contour, bit for bit; the heap's parents
        # are only needed for a path (FrontierState.path_to), so that search waits for one
        res: DijkstraResult = dial_dijkstra(
            walk, (rr - r0, rc - c0) if inside else robot_rc, max_start_offset_cells
        )
    except PoseError:
        if (r0, r1, c0, c1) == (0, h, 0, w):
            raise
        # the same search on the whole grid fails alike, with the grid's own cell coordinates
        modified_dijkstra(walkable_map(b, radius_cells), robot_rc, max_start_offset_cells)
        raise
    ww = c1 - c0
    dist_w = res.dist.reshape(-1)
    d_contour = dist_w[res.contour]
    crow, ccol = np.divmod(res.contour, ww)
    contour = (crow + r0) * w + (ccol + c0)
    is_f = frontier_flags(b, contour)
    if excluded_frontier is not None:
        is_f &= ~excluded_frontier.reshape(-1)[contour]
    if filter_active(cfg):  # slivers and too-small groups are no frontier (mapping.frontier_filter)
        f_flat = contour[is_f]
        g0, n0 = label_cells(f_flat, w)
        is_f[np.flatnonzero(is_f)[frontier_cells_to_drop(b, f_flat, g0, n0, cfg, resolution_m)]] = False
    f_all, f_d = contour[is_f], d_contour[is_f]
    o_all, o_d = contour[~is_f], d_contour[~is_f]
    fo = _order(f_all, f_d, h * w)
    oo = _order(o_all, o_d, h * w)
    f_all, f_d, o_all, o_d = f_all[fo], f_d[fo], o_all[oo], o_d[oo]
    groups_all, n_groups = label_cells(f_all, w)

    if cfg.voxel_size_m is not None:
        kf = np.sort(_voxel_keep(f_all, f_d, w, resolution_m, cfg.voxel_size_m))
        ko = np.sort(_voxel_keep(o_all, o_d, w, resolution_m, cfg.voxel_size_m))
        f_kept, g_kept, fk_d = f_all[kf], groups_all[kf], f_d[kf]
        o_kept, ok_d = o_all[ko], o_d[ko]
    else:
        f_kept, g_kept, fk_d, o_kept, ok_d = f_all, groups_all, f_d, o_all, o_d

    flat = np.concatenate([f_kept, o_kept])
    rows = flat // w
    cols = flat - rows * w
    n = flat.size
    points = np.empty((n, 4), dtype=np.float32)
    if n:
        world = np.stack([(cols + 0.5) * resolution_m, (rows + 0.5) * resolution_m], axis=1)
        xy = np.asarray(to_start(world), dtype=np.float64)
        if xy.shape != (n, 2):
            raise ConfigError(f"frame.world_to_start returned shape {xy.shape}, expected {(n, 2)}")
        points[:, :2] = xy
    points[:, 2] = 0.0
    points[: f_kept.size, 2] = 1.0
    points[:, 3] = np.concatenate([fk_d, ok_d]) * resolution_m
    group_of_point = np.full(n, -1, dtype=np.int64)
    group_of_point[: f_kept.size] = g_kept

    def _rc(fl: np.ndarray) -> np.ndarray:
        r = fl // w
        return np.stack([r, fl - r * w], axis=1).astype(np.int64)

    return FrontierState(
        points=points,
        n_frontier=int(f_kept.size),
        cells=np.stack([rows, cols], axis=1).astype(np.int64),
        n_frontier_groups=n_groups,
        frontier_group_of_point=group_of_point,
        robot_rc=(int(robot_rc[0]), int(robot_rc[1])),
        source_rc=(res.source_rc[0] + r0, res.source_rc[1] + c0),
        resolution_m=float(resolution_m),
        frontier_cells=_rc(f_all),
        obstacle_cells=_rc(o_all),
        frontier_groups=groups_all,
        grid_shape=(h, w),
        window=(r0, r1, c0, c1),
        walkable_window=walk,
        dist_window=res.dist,
        parent_window=res.parent,
        moves_window=res.moves,
        exact_paths=bool(exact_parents),
    )
