"""Pictures of the robot explorer's answers: the robot's map with its pose, the planned path and the goal
(numpy + Pillow, no matplotlib), one per map update of a replayed bag, and a GIF of them."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from frontier4d.occupancy import GridGeometry, classify

MAP_COLOURS = {"free": (255, 255, 255), "occupied": (20, 20, 20), "unknown": (160, 160, 160)}


def map_image(grid: np.ndarray, free_thresh: int = 25, occupied_thresh: int = 65) -> np.ndarray:
    """``uint8 [H, W, 3]`` of an OccupancyGrid array, north up (the image's top row is the grid's last)."""
    occupied, free = classify(grid, free_thresh, occupied_thresh)
    img = np.empty((*grid.shape, 3), dtype=np.uint8)
    img[:] = MAP_COLOURS["unknown"]
    img[free] = MAP_COLOURS["free"]
    img[occupied] = MAP_COLOURS["occupied"]
    return np.ascontiguousarray(img[::-1])


def goal_frame(
    grid: np.ndarray,
    resolution_m: float,
    origin: tuple[float, float, float],
    pose: tuple[float, float, float] | None,
    result: Any,
    *,
    scale: int = 2,
) -> np.ndarray:
    """``uint8 [H * scale, W * scale, 3]``: the map, the planned path (red), the goal (green disc, a line
    along its yaw), the robot (blue disc, a line along its yaw). ``result``: a
    :class:`~frontier4d.robot.GoalResult` or None."""
    from PIL import Image, ImageDraw

    geo = GridGeometry(float(resolution_m), tuple(origin), grid.shape)
    h = grid.shape[0]
    img = Image.fromarray(map_image(grid)).resize((grid.shape[1] * scale, h * scale), Image.NEAREST)
    draw = ImageDraw.Draw(img)

    def px(xy: np.ndarray) -> list[tuple[float, float]]:
        g = geo.map_to_grid(np.asarray(xy, dtype=np.float64).reshape(-1, 2)) / resolution_m
        return [(float(x) * scale, (h - float(y)) * scale) for x, y in g]

    def marker(p: tuple[float, float, float], colour: tuple[int, int, int]) -> None:
        (cx, cy), (ex, ey) = px(np.array([p[:2], (p[0] + 0.4 * math.cos(p[2]), p[1] + 0.4 * math.sin(p[2]))]))
        r = max(3.0, 0.15 / resolution_m * scale)
        draw.ellipse([cx - r, cy - r, cx + r, cy + r], fill=colour)
        draw.line([(cx, cy), (ex, ey)], fill=colour, width=max(1, scale))

    if result is not None and len(result.path) > 1:
        draw.line(px(result.path), fill=(220, 40, 40), width=max(1, scale))
    if result is not None and result.goal is not None:
        marker(result.goal, (30, 170, 30))
    if pose is not None:
        marker(pose, (30, 80, 220))
    return np.asarray(img)


def write_png(frame: np.ndarray, path: str | Path) -> Path:
    from PIL import Image

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(frame).save(out)
    return out


def common_canvas(frames: Sequence[tuple[np.ndarray, tuple[float, float], float]]) -> list[np.ndarray]:
    """Frames of one size for a GIF from ``(image, (x0, y0) of its lower-left corner in the map frame,
    metres per pixel)`` triples of one scale (a SLAM map grows between updates): each is placed on the
    union of their extents, unknown-grey elsewhere."""
    res = frames[0][2]
    x0 = min(f[1][0] for f in frames)
    y0 = min(f[1][1] for f in frames)
    x1 = max(f[1][0] + f[0].shape[1] * res for f in frames)
    y1 = max(f[1][1] + f[0].shape[0] * res for f in frames)
    w, h = int(round((x1 - x0) / res)), int(round((y1 - y0) / res))
    out = []
    for img, (fx, fy), _ in frames:
        canvas = np.empty((h, w, 3), dtype=np.uint8)
        canvas[:] = MAP_COLOURS["unknown"]
        c0 = int(round((fx - x0) / res))
        r0 = h - int(round((fy - y0) / res)) - img.shape[0]
        canvas[r0 : r0 + img.shape[0], c0 : c0 + img.shape[1]] = img
        out.append(canvas)
    return out
