"""One update's map as the explorer reads it (:class:`MapView`): the robot's OccupancyGrid and the policy's
belief grid resampled from it, the conversions between map-frame points, robot cells and policy cells,
and the checks a goal must pass on both grids (known free, clear of obstacles by the robot's radius)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import ndimage

from frontier4d.grid import FREE, UNKNOWN, disc_offsets, mask_bbox
from frontier4d.robot.grid import GridGeometry, resample_grid

PAD_CELLS = 1
"""Unknown cells added around the resampled grid on every side."""


class MapView:
    """One update's map: the robot's grid (``grid`` and its geometry, classes by the thresholds) and the
    policy's belief grid (``belief``, padded by :data:`PAD_CELLS`), with the conversions between them."""

    def __init__(
        self, grid: np.ndarray, geo: GridGeometry, policy_res_m: float, free_thresh: int, occupied_thresh: int
    ) -> None:
        self.grid, self.geo = grid, geo
        self.free_t, self.occ_t = free_thresh, occupied_thresh
        self.res = policy_res_m
        self.belief, n_free, n_occ = resample_grid(
            grid, geo.resolution_m, policy_res_m, free_thresh, occupied_thresh, PAD_CELLS, with_counts=True
        )
        cell_m2 = geo.resolution_m**2
        self.free_area_m2 = n_free * cell_m2
        self.known_area_m2 = (n_free + n_occ) * cell_m2

    def classes(self, a0: int, a1: int, b0: int, b1: int) -> tuple[np.ndarray, np.ndarray]:
        """(occupied, free) masks of the robot's grid on rows ``a0:a1``, columns ``b0:b1``."""
        g = self.grid[a0:a1, b0:b1]
        return g >= self.occ_t, (g >= 0) & (g <= self.free_t)

    # conversions: map frame <-> grid-frame metres <-> policy cells (padded) / policy world metres
    def policy_cell(self, x: float, y: float) -> tuple[int, int]:
        gx, gy = self.geo.map_to_grid(np.array([[x, y]]))[0]
        return int(math.floor(gy / self.res)) + PAD_CELLS, int(math.floor(gx / self.res)) + PAD_CELLS

    def policy_world(self, x: float, y: float) -> tuple[float, float]:
        """Map-frame point -> the policy grid's own metric frame (``frontier4d.grid``: padded grid)."""
        gx, gy = self.geo.map_to_grid(np.array([[x, y]]))[0]
        return float(gx + PAD_CELLS * self.res), float(gy + PAD_CELLS * self.res)

    def cells_to_map(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Centres of policy cells -> map-frame points ``(N, 2)``."""
        gx = (np.asarray(cols, dtype=np.float64) - PAD_CELLS + 0.5) * self.res
        gy = (np.asarray(rows, dtype=np.float64) - PAD_CELLS + 0.5) * self.res
        return self.geo.grid_to_map(np.stack([gx, gy], axis=1))

    def policy_to_map(self, r: int, c: int) -> tuple[float, float]:
        p = self.cells_to_map(np.array([r]), np.array([c]))[0]
        return float(p[0]), float(p[1])

    def path_to(self, state: Any, rc: tuple[int, int]) -> np.ndarray:
        cells = state.path_to(*rc)
        return self.cells_to_map(cells[:, 0], cells[:, 1])

    def nearest_reachable(self, state: Any, rc: tuple[int, int], k: int) -> tuple[int, int] | None:
        """``rc`` when reachable, else the reachable cell nearest it within ``k`` cells, else None."""
        best, best_d = None, math.inf
        for dr in range(-k, k + 1):
            for dc in range(-k, k + 1):
                cand = (rc[0] + dr, rc[1] + dc)
                if dr * dr + dc * dc < best_d and self.reachable(state, cand):
                    best, best_d = cand, dr * dr + dc * dc
        return best

    def reachable(self, state: Any, rc: tuple[int, int]) -> bool:
        r0, r1, c0, c1 = state.window
        return (
            r0 <= rc[0] < r1
            and c0 <= rc[1] < c1
            and bool(np.isfinite(state.dist_window[rc[0] - r0, rc[1] - c0]))
        )

    def has_unknown_near(self, rc: tuple[int, int], k: int = 1) -> bool:
        """Whether an unknown policy cell lies within ``k`` cells (Chebyshev) of ``rc``."""
        h, w = self.belief.shape
        r, c = rc
        if not (0 <= r < h and 0 <= c < w):
            return False
        return bool((self.belief[max(r - k, 0) : r + k + 1, max(c - k, 0) : c + k + 1] == UNKNOWN).any())

    def stamp(self, mask: np.ndarray, r: int, c: int, disc: np.ndarray, k: int) -> None:
        """``mask |= disc`` centred on ``(r, c)`` (``disc`` is ``(2k+1)^2``), clipped to the grid."""
        h, w = mask.shape
        a0, a1, b0, b1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
        if a0 < a1 and b0 < b1:
            mask[a0:a1, b0:b1] |= disc[a0 - r + k : a1 - r + k, b0 - c + k : b1 - c + k]

    def _frontier_cells(self) -> np.ndarray:
        """``bool`` policy grid: free cells with an unknown 8-neighbour (walkable or not); computed on
        the box of the free cells grown by one cell (none lies outside it)."""
        out = np.zeros(self.belief.shape, dtype=bool)
        box = mask_bbox(self.belief == FREE)
        if box is None:
            return out
        h, w = self.belief.shape
        r0, r1, c0, c1 = max(box[0] - 1, 0), min(box[1] + 1, h), max(box[2] - 1, 0), min(box[3] + 1, w)
        b = self.belief[r0:r1, c0:c1]
        near = ndimage.binary_dilation(b == UNKNOWN, structure=np.ones((3, 3), dtype=bool))
        out[r0:r1, c0:c1] = (b == FREE) & near
        return out

    def has_any_frontier(self) -> bool:
        return bool(self._frontier_cells().any())

    def small_frontier_groups(self, min_cells: float) -> np.ndarray | None:
        """``bool`` policy grid: the cells of the 8-connected frontier groups of fewer than ``min_cells``
        cells (on the free cells next to unknown ones), None when there is none."""
        f = self._frontier_cells()
        labels, n = ndimage.label(f, structure=np.ones((3, 3), dtype=bool))
        if n == 0:
            return None
        sizes = np.bincount(labels.ravel(), minlength=n + 1)
        small = sizes < min_cells
        small[0] = False
        return small[labels] if small.any() else None

    def signature(self, xy: tuple[float, float], half_m: float) -> tuple[float, float]:
        """(known m^2, occupied m^2) of the robot's grid in the square of half side ``half_m`` around the
        map-frame point ``xy`` (what the blacklist compares to notice a change near an entry)."""
        r, c = self.geo.cell_of(*xy)
        k = int(math.ceil(half_m / self.geo.resolution_m))
        h, w = self.grid.shape
        a0, a1, b0, b1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
        if a0 >= a1 or b0 >= b1:
            return 0.0, 0.0
        occupied, free = self.classes(a0, a1, b0, b1)
        occ = float(np.count_nonzero(occupied))
        known = occ + float(np.count_nonzero(free))
        m2 = self.geo.resolution_m**2
        return known * m2, occ * m2

    def clear_goals(self, rows: np.ndarray, cols: np.ndarray, radius_m: float) -> np.ndarray:
        """``bool [N]``: the policy cells whose centre lies on a free cell of the robot's grid, at least
        ``radius_m`` from the centre of every occupied cell."""
        return self.clear_points(self.cells_to_map(rows, cols), radius_m)

    def _robot_cells(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(points, rows, cols, inside)``: the map-frame points ``(N, 2)`` in the robot grid's metric
        frame, their cells, and which of those lie on the grid."""
        pts = self.geo.map_to_grid(xy)
        res = self.geo.resolution_m
        r = np.floor(pts[:, 1] / res).astype(np.int64)
        c = np.floor(pts[:, 0] / res).astype(np.int64)
        h, w = self.grid.shape
        return pts, r, c, (r >= 0) & (r < h) & (c >= 0) & (c < w)

    def clear_policy_cells(self, rows: np.ndarray, cols: np.ndarray, radius_m: float) -> np.ndarray:
        """``bool [N]``: the policy cells with no obstacle within ``radius_m`` on a 1/16 m planner's grid:
        no policy cell whose centre lies on an occupied cell of the robot's grid has its centre within
        ``radius_m`` (the rule of the simulator's C-space). The goal's clearance on the robot's grid
        alone (:meth:`clear_points`) measures to the robot's cell centres, which lie up to half a cell
        from a planner cell's; a goal clear by it can be within the radius of an obstacle on the
        planner's grid, and the navigation stack then refuses it as unreachable. A planner cell counts
        as occupied by its centre, not conservatively (as the policy's belief does), so this check is
        the planner's own where the two grids share a corner (as the simulator robot's do)."""
        rows = np.asarray(rows, dtype=np.int64)
        cols = np.asarray(cols, dtype=np.int64)
        if rows.size == 0:
            return np.zeros(0, dtype=bool)
        dr, dc = disc_offsets(radius_m / self.res)
        rr = (rows[:, None] + dr[None, :]).ravel()
        cc = (cols[:, None] + dc[None, :]).ravel()
        _, gr, gc, inside = self._robot_cells(self.cells_to_map(rr, cc))
        occ = np.zeros(rr.size, dtype=bool)
        occ[inside] = self.grid[gr[inside], gc[inside]] >= self.occ_t
        return ~occ.reshape(rows.size, -1).any(axis=1)

    def clear_points(self, xy: np.ndarray, radius_m: float) -> np.ndarray:
        """``bool [N]``: the map-frame points ``(N, 2)`` on a free cell of the robot's grid, at least
        ``radius_m`` from the centre of every occupied cell."""
        pts, fr, fc, inside = self._robot_cells(xy)
        res = self.geo.resolution_m
        h, w = self.grid.shape
        ok = np.zeros(len(pts), dtype=bool)
        v = self.grid[fr[inside], fc[inside]]
        ok[inside] = (v >= 0) & (v <= self.free_t)
        if not ok.any():
            return ok
        k = int(math.ceil(radius_m / res)) + 2
        a0, a1 = max(int(fr[ok].min()) - k, 0), min(int(fr[ok].max()) + k + 1, h)
        b0, b1 = max(int(fc[ok].min()) - k, 0), min(int(fc[ok].max()) + k + 1, w)
        orr, occ = np.nonzero(self.grid[a0:a1, b0:b1] >= self.occ_t)
        if orr.size:
            oxy = np.stack([(occ + b0 + 0.5) * res, (orr + a0 + 0.5) * res], axis=1)
            idx = np.flatnonzero(ok)
            d2 = ((pts[idx, None, :] - oxy[None, :, :]) ** 2).sum(axis=2).min(axis=1)
            ok[idx] = d2 >= radius_m * radius_m
        return ok

    def facing_unknown(
        self, f_rc: tuple[int, int], goal_rc: tuple[int, int], state: Any, robot_yaw: float
    ) -> float:
        """Map-frame yaw at the goal: towards the unknown cells within 1 m of the frontier cell; without
        any, along the path's last step; without that, the robot's yaw."""
        k = int(round(1.0 / self.res))
        h, w = self.belief.shape
        r, c = f_rc
        a0, a1, b0, b1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
        ur, uc = np.nonzero(self.belief[a0:a1, b0:b1] == UNKNOWN)
        if ur.size:
            dy = float((ur + a0).mean() - goal_rc[0])
            dx = float((uc + b0).mean() - goal_rc[1])
            if dx or dy:
                return self.geo.yaw_to_map(math.atan2(dy, dx))
        path = state.path_to(*goal_rc)
        if len(path) >= 2:
            dy, dx = (path[-1] - path[-2]).astype(float)
            return self.geo.yaw_to_map(math.atan2(dy, dx))
        return float(robot_yaw)
