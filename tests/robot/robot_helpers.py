"""Checks shared by the robot tests: what every goal of the explorer must satisfy on the robot's grid."""

from __future__ import annotations

import math

import numpy as np

from frontier4d.robot.grid import GridGeometry, classify


def check_goal(result, grid, resolution_m, origin, radius_m=0.15, free_thresh=25, occupied_thresh=65):
    """Assert the goal of ``result`` is a known-free cell of ``grid`` at least ``radius_m`` from the
    centre of every occupied cell, and that its path stays off occupied cells and ends at the goal."""
    assert result.goal is not None
    occupied, free = classify(grid, free_thresh, occupied_thresh)
    geo = GridGeometry(resolution_m, tuple(origin), grid.shape)
    x, y, yaw = result.goal
    assert math.isfinite(yaw) and -math.pi <= yaw <= math.pi
    r, c = geo.cell_of(x, y)
    assert 0 <= r < grid.shape[0] and 0 <= c < grid.shape[1]
    assert free[r, c], f"goal ({x}, {y}) on a cell of value {grid[r, c]}"
    gxy = geo.map_to_grid(np.array([[x, y]]))[0]
    orr, occ = np.nonzero(occupied)
    if orr.size:
        d = np.hypot((occ + 0.5) * resolution_m - gxy[0], (orr + 0.5) * resolution_m - gxy[1]).min()
        assert d >= radius_m - 1e-9, f"goal {d:.3f} m from an obstacle"
    path = np.asarray(result.path)
    assert path.shape[1] == 2 and len(path) >= 1
    assert np.allclose(path[-1], (x, y))
    for px, py in path:
        pr, pc = geo.cell_of(px, py)
        if 0 <= pr < grid.shape[0] and 0 <= pc < grid.shape[1]:
            assert not occupied[pr, pc], f"path point ({px}, {py}) on an obstacle"
    steps = np.hypot(*np.diff(path, axis=0).T) if len(path) > 1 else np.zeros(0)
    assert (steps[:-1] <= 1.5 * 0.0625 + 1e-9).all(), "the path jumps"
    assert len(steps) == 0 or steps[-1] <= 3 * 0.0625, "the path's last step jumps"
