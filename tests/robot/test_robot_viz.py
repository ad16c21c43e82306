"""Pictures of the explorer's answers (frontier4d.viz.robot)."""

from __future__ import annotations

import numpy as np

from frontier4d.robot import Explorer, ExplorerConfig
from frontier4d.viz.robot import MAP_COLOURS, common_canvas, goal_frame, map_image


def test_map_image_is_north_up():
    g = np.full((4, 3), -1, dtype=np.int8)
    g[0, 0] = 100  # the lowest row of the grid: the image's last row
    g[3, 2] = 0
    img = map_image(g)
    assert tuple(img[3, 0]) == MAP_COLOURS["occupied"] and tuple(img[0, 2]) == MAP_COLOURS["free"]


def test_goal_frame_draws_the_robot_path_and_goal(snapshots):
    s = snapshots[2]
    r = Explorer(ExplorerConfig(policy="greedy")).update(s.grid, s.resolution_m, s.origin, s.pose)
    img = goal_frame(s.grid, s.resolution_m, s.origin, s.pose, r, scale=2)
    assert img.shape == (2 * s.grid.shape[0], 2 * s.grid.shape[1], 3)
    h = s.grid.shape[0]

    def at(x, y):
        col = int((x - s.origin[0]) / s.resolution_m * 2)
        row = int((h - (y - s.origin[1]) / s.resolution_m) * 2)
        return tuple(img[min(row, 2 * h - 1), col])

    assert at(*r.goal[:2]) == (30, 170, 30) and at(*s.pose[:2]) == (30, 80, 220)
    mid = r.path[len(r.path) // 2]
    assert at(*mid) in ((220, 40, 40), (30, 80, 220), (30, 170, 30))


def test_common_canvas_places_a_growing_map():
    a = np.zeros((2, 2, 3), dtype=np.uint8)
    b = np.full((3, 4, 3), 7, dtype=np.uint8)
    out = common_canvas([(a, (0.0, 0.0), 1.0), (b, (-1.0, -1.0), 1.0)])
    assert all(f.shape == (3, 4, 3) for f in out)
    assert (out[0][0:2, 1:3] == 0).all() and tuple(out[0][2, 0]) == MAP_COLOURS["unknown"]
    assert (out[1] == 7).all()
