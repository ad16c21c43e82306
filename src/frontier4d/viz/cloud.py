"""Pictures of the 4D point cloud a frontier policy reads (paper Sec. IV-B, Fig. 3) and of an episode.

* :func:`plot_cloud`: one observation in the robot's start frame: obstacle points grey, frontier points
  coloured by their geodesic distance ``d`` or by a policy's scores (``dgcnn``'s Q-values), the chosen
  point and the robot marked.
* :class:`EpisodeRecorder` / :func:`write_gif`: the belief map with the path so far, one frame per
  decision, as an animated GIF (numpy + Pillow, no matplotlib; memory bounded on any episode).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from frontier4d.errors import ConfigError
from frontier4d.viz.common import save_figure
from frontier4d.viz.sim import belief_image


def plot_cloud(
    obs: dict,
    out_path: str | Path,
    *,
    scores: np.ndarray | None = None,
    chosen: int | None = None,
    robot_xy: Sequence[float] | None = None,
    title: str | None = None,
    score_label: str = "Q-value",
    excluded: np.ndarray | None = None,
) -> Path:
    """Draw the cloud of a frontier observation (``points`` x, y, b, d; ``valid_mask``) to a PNG.

    Args:
        obs: an observation of ``frontier4d/Explore-v0`` (padded rows are skipped).
        out_path: the PNG to write (parent folders are created).
        scores: one score per observation row (e.g. ``DGCNNPolicy.q_values(obs)``); frontier rows with a
            finite score are coloured by it, the others (voxel-dropped, ``-inf``) drawn as hollow rings.
            Default: frontier rows coloured by their geodesic distance ``d`` in metres.
        chosen: the row the policy picked, marked with a red star.
        robot_xy: the robot's position in the start frame, marked with a black triangle.
        title: the figure title.
        score_label: the colour bar's label when ``scores`` are given.
        excluded: ``bool`` per row: frontier rows the policy may not choose (e.g. ``dgcnn``'s dead-end
            mask), crossed out in red.

    Returns:
        The path written.
    """
    pts = np.asarray(obs["points"], dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 4:
        raise ConfigError(f"plot_cloud needs obs['points'] of shape (N, 4), got {pts.shape}")
    n = len(pts)
    valid = np.asarray(obs.get("valid_mask", np.ones(n)), dtype=bool)
    frontier = pts[:, 2] > 0.5
    if scores is not None:
        scores = np.asarray(scores, dtype=np.float64)
        if scores.shape != (n,):
            raise ConfigError(f"plot_cloud: scores must have one value per row ({n}), got {scores.shape}")
    fig = Figure(figsize=(6.4, 5.2))
    ax = fig.add_subplot()
    obstacle = valid & ~frontier
    ax.scatter(pts[obstacle, 0], pts[obstacle, 1], s=2, c="0.45", linewidths=0, label="obstacle points")
    front = valid & frontier
    if scores is None:
        values, label = pts[front, 3], "geodesic distance d [m]"
        shown = np.flatnonzero(front)
    else:
        finite = front & np.isfinite(scores)
        shown, values, label = np.flatnonzero(finite), scores[finite], score_label
        unscored = front & ~finite
        if unscored.any():
            ax.scatter(
                pts[unscored, 0], pts[unscored, 1], s=5, facecolors="none", edgecolors="0.6",
                linewidths=0.4, alpha=0.6, label="frontier, not scored (voxel-merged)",
            )  # fmt: skip
    if len(shown):
        sc = ax.scatter(pts[shown, 0], pts[shown, 1], s=9, c=values, cmap="viridis", linewidths=0)
        fig.colorbar(sc, ax=ax, label=label, shrink=0.85)
    if excluded is not None:
        excluded = np.asarray(excluded, dtype=bool)
        if excluded.shape != (n,):
            raise ConfigError(f"plot_cloud: excluded must have one flag per row ({n}), got {excluded.shape}")
        x = excluded & front
        if x.any():
            ax.scatter(
                pts[x, 0], pts[x, 1], s=10, marker="x", c="tab:red", linewidths=0.6, label="masked out"
            )
    if chosen is not None:
        if not (0 <= int(chosen) < n and front[int(chosen)]):
            raise ConfigError(f"plot_cloud: chosen row {chosen} is not a frontier point of the observation")
        c = pts[int(chosen)]
        ax.plot(c[0], c[1], "*", color="tab:red", markersize=14, markeredgecolor="k", label="chosen")
    if robot_xy is not None:
        ax.plot(robot_xy[0], robot_xy[1], "^", color="k", markersize=8, label="robot")
    ax.set_aspect("equal")
    ax.invert_yaxis()  # y down, as in the map pictures (the start frame is the map frame turned)
    ax.set_xlabel("x in the start frame [m]")
    ax.set_ylabel("y in the start frame [m]")
    fig.legend(loc="lower center", ncol=4, fontsize=7, frameon=False)
    nf = int(front.sum())
    ax.set_title(title or f"4D point cloud: {nf} frontier, {int(obstacle.sum())} obstacle points", fontsize=9)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return save_figure(fig, out_path)


class EpisodeRecorder:
    """Frames of an episode for :func:`write_gif`, kept small: each :meth:`record` stores the belief map
    (every ``step``-th cell, so that its longer side is at most ``max_side`` pixels) and the pose; past
    ``2 * max_frames`` records every other one is dropped and from then on only every other call is
    kept, so memory stays bounded on any episode length or map size."""

    def __init__(self, max_frames: int = 200, max_side: int = 480) -> None:
        if max_frames < 2 or max_side < 16:
            raise ConfigError(
                f"EpisodeRecorder: max_frames >= 2 and max_side >= 16, got {max_frames}, {max_side}"
            )
        self.max_frames, self.max_side = int(max_frames), int(max_side)
        self._records: list[tuple[np.ndarray, int, tuple[float, float]]] = []
        self._every, self._calls = 1, 0
        self._last = None
        self._trajectory: list[tuple[float, float]] = []
        self._cells_per_px, self._resolution, self._radius_m = 1, 1.0, 0.15

    def record(self, sim) -> None:
        """Store the current belief and pose of ``sim`` (a :class:`~frontier4d.sim.Simulator`)."""
        h, w = sim.belief.shape
        self._cells_per_px = max(1, -(-max(h, w) // self.max_side))
        self._resolution = float(sim.resolution_m)
        self._radius_m = float(sim.config.robot_radius_m)
        if len(sim.trajectory) < len(self._trajectory):  # a new episode of the same simulator
            self._trajectory = []
        # only the poses added since the last call: a record costs the same late in a long episode
        self._trajectory.extend((float(t[0]), float(t[1])) for t in sim.trajectory[len(self._trajectory) :])
        entry = (
            sim.belief[:: self._cells_per_px, :: self._cells_per_px].copy(),
            len(self._trajectory),
            (float(sim.pose[0]), float(sim.pose[1])),
        )
        self._last = entry
        self._calls += 1
        if (self._calls - 1) % self._every:
            return
        self._records.append(entry)
        if len(self._records) >= 2 * self.max_frames:
            self._records = self._records[::2]
            self._every *= 2

    def __len__(self) -> int:
        return len(self._records)

    def frames(self, scale: int | None = None) -> list[np.ndarray]:
        """The recorded frames as RGB ``uint8`` arrays (the last call's state always last), thinned to
        at most ``max_frames``; ``scale``: pixels per stored cell (default: up to ``max_side``)."""
        recs = list(self._records)
        if self._last is not None and (not recs or recs[-1] is not self._last):
            recs.append(self._last)
        if not recs:
            raise ConfigError("EpisodeRecorder: nothing recorded")
        stride = -(-len(recs) // self.max_frames)  # evenly spaced in time, the last state always shown
        keep = list(range(0, len(recs) - 1, stride)) + [len(recs) - 1]
        if len(keep) > self.max_frames:
            del keep[-2]
        h, w = recs[0][0].shape
        scale = int(scale) if scale is not None else max(1, round(self.max_side / max(h, w)))
        px = scale / (self._resolution * self._cells_per_px)  # pixels per metre
        traj = [(x * px, y * px) for x, y in self._trajectory]
        r = max(2.0, self._radius_m * px)  # the robot's disc, at least 2 pixels
        return [_frame(recs[i][0], traj[: recs[i][1]], recs[i][2], px, scale, r) for i in keep]


def sim_frame(sim, scale: int = 1) -> np.ndarray:
    """``uint8 [H*scale, W*scale, 3]``: ``sim``'s belief map with its path so far (red), the start
    (green) and the robot's disc (blue); what the environments' ``rgb_array`` render returns."""
    px = scale / float(sim.resolution_m)
    traj = [(float(t[0]) * px, float(t[1]) * px) for t in sim.trajectory]
    r = max(1.0, float(sim.config.robot_radius_m) * px)
    return _frame(sim.belief, traj, (float(sim.pose[0]), float(sim.pose[1])), px, int(scale), r)


def _frame(
    belief: np.ndarray, traj: list, pose: tuple[float, float], px: float, scale: int, r: float
) -> np.ndarray:
    from PIL import Image, ImageDraw

    img = Image.fromarray(belief_image(belief)).resize(
        (belief.shape[1] * scale, belief.shape[0] * scale), Image.NEAREST
    )
    draw = ImageDraw.Draw(img)
    if len(traj) > 1:
        draw.line(traj, fill=(220, 30, 30), width=max(1, scale // 2))
    if traj:
        sx, sy = traj[0]
        draw.ellipse([sx - 3, sy - 3, sx + 3, sy + 3], fill=(30, 160, 30))
    x, y = pose[0] * px, pose[1] * px
    draw.ellipse([x - r, y - r, x + r, y + r], fill=(30, 80, 220))
    return np.asarray(img)


def write_gif(frames: Sequence[np.ndarray], out_path: str | Path, *, fps: float = 10.0) -> Path:
    """Write ``frames`` (RGB ``uint8`` arrays of one shape) as an animated GIF that loops; the last
    frame is held for a second."""
    from PIL import Image

    if not frames:
        raise ConfigError("write_gif: no frames to write")
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    ms = int(round(1000.0 / fps))
    durations = [ms] * (len(images) - 1) + [1000]
    images[0].save(out, save_all=True, append_images=images[1:], duration=durations, loop=0)
    return out
