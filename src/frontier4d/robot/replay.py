"""``frontier4d replay BAG --out DIR``: the explorer on every map update of a recorded ROS 1 or ROS 2 bag.

Each ``nav_msgs/OccupancyGrid`` on the map topic, with the latest pose before it (a pose topic, or
``/tf``), is one :meth:`~frontier4d.robot.Explorer.update`; the answers go to ``DIR/goals.csv`` (one row
per update: ``stamp`` (the map's header stamp, s), ``goal_x``, ``goal_y``, ``goal_yaw`` (map frame; empty
without a goal), ``reason``, ``done``, ``ms`` (compute time), ``explored_area_m2``, ``n_frontier_cells``,
``error``) and to a picture per update (``DIR/frames/update_NNNN.png``) or one ``DIR/replay.gif``. A map
before any pose is skipped (counted); a map message that is no usable OccupancyGrid (its data does not
hold width x height cells) or an update the explorer refuses (a pose outside that map, say) is a row
with ``reason`` ``error`` and the message, as the ROS node logs it and waits for the next map.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from frontier4d.errors import Frontier4DError, MapError
from frontier4d.robot.bags import read_map_updates
from frontier4d.viz.cloud import write_gif
from frontier4d.viz.robot import common_canvas, goal_frame, write_png

CSV_FIELDS = (
    "stamp",
    "goal_x",
    "goal_y",
    "goal_yaw",
    "reason",
    "done",
    "ms",
    "explored_area_m2",
    "n_frontier_cells",
    "error",
)

MAX_GIF_FRAMES = 200


@dataclass
class ReplaySummary:
    """What a replay did: map updates run, skipped (no pose yet), refused (an error row), files written."""

    updates: int
    skipped: int
    errors: int
    csv_path: Path
    pictures: list[Path]


def replay_bag(
    bag: str | Path,
    out: str | Path,
    explorer: Any,
    *,
    map_topic: str = "/map",
    pose_topic: str | None = None,
    global_frame: str = "map",
    robot_frame: str = "base_link",
    gif: bool = False,
    pictures: bool = True,
) -> ReplaySummary:
    """Run ``explorer`` (an :class:`~frontier4d.robot.Explorer`) on the bag's map updates (module
    docstring) and write ``goals.csv`` and the pictures into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "goals.csv"
    rows: list[dict[str, Any]] = []
    written: list[Path] = []
    frames: list[tuple[np.ndarray, tuple[float, float], float]] = []
    skipped = errors = 0
    scale = 2
    for u in read_map_updates(bag, map_topic, pose_topic, global_frame, robot_frame):
        if u.pose is None:
            skipped += 1
            continue
        row: dict[str, Any] = {"stamp": f"{u.stamp_s:.9f}", "error": ""}
        result = None
        try:
            if u.grid is None:
                raise MapError(u.error)
            result = explorer.update(u.grid, u.resolution_m, u.origin, u.pose)
        except Frontier4DError as exc:
            errors += 1
            row.update(reason="error", done="", ms="", error=str(exc))
        if result is not None:
            g = result.goal
            row.update(
                goal_x="" if g is None else f"{g[0]:.4f}",
                goal_y="" if g is None else f"{g[1]:.4f}",
                goal_yaw="" if g is None else f"{g[2]:.4f}",
                reason=result.reason,
                done=int(result.done),
                ms=f"{result.compute_ms:.1f}",
                explored_area_m2=f"{result.explored_area_m2:.3f}",
                n_frontier_cells=result.n_frontier_cells,
            )
        rows.append(row)
        if pictures and u.grid is not None:
            img = goal_frame(u.grid, u.resolution_m, u.origin, u.pose, result, scale=scale)
            if gif:
                frames.append((img, (u.origin[0], u.origin[1]), u.resolution_m / scale))
            else:
                written.append(write_png(img, out / "frames" / f"update_{len(rows):04d}.png"))
    if not rows:
        raise MapError(f"{bag}: no map update with a pose before it (skipped {skipped} maps without one)")
    with csv_path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS, restval="")
        w.writeheader()
        w.writerows(rows)
    if frames:
        if len(frames) > MAX_GIF_FRAMES:
            keep = np.unique(np.linspace(0, len(frames) - 1, MAX_GIF_FRAMES).round().astype(int))
            frames = [frames[i] for i in keep]
        if len({f[2] for f in frames}) > 1:  # maps of several resolutions: one scale per picture
            frames = [f for f in frames if f[2] == frames[-1][2]]
        written.append(write_gif(common_canvas(frames), out / "replay.gif", fps=4.0))
    return ReplaySummary(len(rows), skipped, errors, csv_path, written)
