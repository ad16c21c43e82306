"""Pictures of a team episode: the team's map with every robot's path and disc in its own colour
(the team env's ``rgb_array`` render, the frames of ``frontier4d demo --robots K --gif``, the final PNG)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from frontier4d.viz.sim import belief_image

ROBOT_COLOURS: tuple[tuple[int, int, int], ...] = (
    (220, 30, 30),
    (30, 80, 220),
    (30, 160, 30),
    (230, 140, 0),
    (150, 40, 200),
    (0, 170, 170),
    (200, 60, 140),
    (120, 90, 40),
)
"""RGB of robot 0, 1, ... (paths and discs)."""


def team_image(
    belief: np.ndarray,
    paths_px: Sequence[Sequence[tuple[float, float]]],
    radius_px: float,
    scale: int = 1,
    goals_px: Sequence[tuple[float, float] | None] | None = None,
) -> np.ndarray:
    """``uint8 [H*scale, W*scale, 3]``: ``belief`` with robot ``i``'s path ``paths_px[i]`` (pixel
    coordinates of the scaled image, the last point its position) as a line, its start as a dot, its
    disc, and its goal (``goals_px[i]``) as a ring, in :data:`ROBOT_COLOURS` ``[i]``."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(belief_image(belief)).resize(
        (belief.shape[1] * scale, belief.shape[0] * scale), Image.NEAREST
    )
    draw = ImageDraw.Draw(img)
    for i, path in enumerate(paths_px):
        colour = ROBOT_COLOURS[i % len(ROBOT_COLOURS)]
        if len(path) > 1:
            draw.line(list(path), fill=colour, width=max(1, scale // 2))
        if path:
            sx, sy = path[0]
            draw.rectangle([sx - 2, sy - 2, sx + 2, sy + 2], fill=colour)
            x, y = path[-1]
            draw.ellipse([x - radius_px, y - radius_px, x + radius_px, y + radius_px], fill=colour)
        goal = goals_px[i] if goals_px is not None and i < len(goals_px) else None
        if goal is not None:
            gx, gy = goal
            draw.ellipse([gx - 4, gy - 4, gx + 4, gy + 4], outline=colour, width=2)
    return np.asarray(img)


def team_frame(team, scale: int = 1, goals: Sequence[tuple[int, int] | None] | None = None) -> np.ndarray:
    """:func:`team_image` of a :class:`~frontier4d.team.TeamSimulator` now: the team's map, every robot's
    path so far (one point per tick) and disc; ``goals``: goal cells (padded grid) to ring."""
    px = scale / float(team.resolution_m)
    xy = np.stack(team.positions_per_tick) * px  # [T, K, 2]
    paths = [[(float(x), float(y)) for x, y in xy[:, i]] for i in range(xy.shape[1])]
    rings = None
    if goals is not None:
        rings = [None if g is None else ((g[1] + 0.5) * scale, (g[0] + 0.5) * scale) for g in goals]
    radius = max(1.0, float(team.config.robot_radius_m) * px)
    return team_image(team.team_belief, paths, radius, scale, rings)


class TeamRecorder:
    """Frames of a team episode, one per :meth:`record` call, keeping at most ``max_frames`` evenly
    spaced ones (the first and the last always)."""

    def __init__(self, max_frames: int = 200, scale: int = 2) -> None:
        self.max_frames = max_frames
        self.scale = scale
        self._snapshots: list[tuple[np.ndarray, int, list]] = []

    def record(self, env) -> None:
        """Keep the team env's map, the ticks so far and the robots' goals (drawn at the end)."""
        u = env.unwrapped
        self._snapshots.append((u.team.team_belief.copy(), len(u.team.positions_per_tick), u.team_goals()))
        self._team = u.team

    def frames(self) -> list[np.ndarray]:
        n = len(self._snapshots)
        if n == 0:
            return []
        keep = np.unique(np.linspace(0, n - 1, min(n, self.max_frames)).round().astype(int))
        team = self._team
        px = self.scale / float(team.resolution_m)
        xy = np.stack(team.positions_per_tick) * px
        radius = max(1.0, float(team.config.robot_radius_m) * px)
        out = []
        for i in keep:
            belief, ticks, goals = self._snapshots[i]
            paths = [[(float(x), float(y)) for x, y in xy[:ticks, k]] for k in range(xy.shape[1])]
            rings = [
                None if g is None else ((g[1] + 0.5) * self.scale, (g[0] + 0.5) * self.scale) for g in goals
            ]
            out.append(team_image(belief, paths, radius, self.scale, rings))
        return out


def save_team_png(team, out_path: str | Path, title: str | None = None, scale: int = 3) -> Path:
    """The team's final map with every robot's path (:func:`team_frame`) as a PNG, with a title bar."""
    from PIL import Image, ImageDraw

    frame = Image.fromarray(team_frame(team, scale))
    if title:
        bar = Image.new("RGB", (frame.width, 18), (255, 255, 255))
        ImageDraw.Draw(bar).text((4, 3), title, fill=(0, 0, 0))
        full = Image.new("RGB", (frame.width, frame.height + 18), (255, 255, 255))
        full.paste(bar, (0, 0))
        full.paste(frame, (0, 18))
        frame = full
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    frame.save(out)
    return out
