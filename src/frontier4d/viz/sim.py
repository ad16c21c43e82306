"""Pictures of a simulator state: belief map, trajectory and the last laser scan (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from frontier4d.grid import FREE, OCCUPIED, UNKNOWN

BELIEF_COLOURS = {FREE: (255, 255, 255), OCCUPIED: (20, 20, 20), UNKNOWN: (160, 160, 160)}
"""RGB of each belief code: free white, occupied near-black, unknown grey."""


def belief_image(belief: np.ndarray) -> np.ndarray:
    """``uint8 [H, W, 3]`` picture of a belief map (numpy only; no matplotlib)."""
    lut = np.zeros((256, 3), dtype=np.uint8)
    for code, rgb in BELIEF_COLOURS.items():
        lut[code] = rgb
    return lut[np.asarray(belief, dtype=np.uint8)]


def draw_belief(
    sim,
    path,
    *,
    trajectory: bool = True,
    scan: bool = True,
    ground_truth: bool = False,
    title: str | None = None,
    dpi: int = 120,
) -> Path:
    """Draw ``sim``'s current belief map (in metres, padded frame) to a PNG at ``path``.

    Args:
        sim: a :class:`frontier4d.sim.Simulator` (after ``reset``).
        path: output file; parent folders are created.
        trajectory: overlay the executed trajectory (red) with start (green dot) and current pose (arrow).
        scan: overlay the most recent laser scan (beams from the robot to their measured endpoints).
        ground_truth: faintly overlay the ground-truth obstacles (blue) to show what is still unknown.
        title: figure title; default names the map, step count, explored ratio and path length.
        dpi: resolution of the PNG.

    Returns:
        The path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    res = sim.resolution_m
    h, w = sim.belief.shape
    extent = (0.0, w * res, h * res, 0.0)
    fig, ax = plt.subplots(figsize=(max(3.0, min(12.0, w / 40)), max(3.0, min(12.0, h / 40))))
    try:
        ax.imshow(belief_image(sim.belief), extent=extent, interpolation="nearest")
        if ground_truth:
            overlay = np.zeros((h, w, 4))
            overlay[sim.gt != 0] = (0.1, 0.3, 1.0, 0.25)
            ax.imshow(overlay, extent=extent, interpolation="nearest")
        x, y, th = sim.pose
        if scan:
            ang, rng_m, _ = sim.last_scan
            reach = np.clip(rng_m, 0.0, sim.config.laser_range_m)
            ex, ey = x + reach * np.cos(ang), y + reach * np.sin(ang)
            segs = np.stack(
                [np.stack([np.full_like(ex, x), ex], 1), np.stack([np.full_like(ey, y), ey], 1)], 2
            )
            from matplotlib.collections import LineCollection

            ax.add_collection(LineCollection(segs, colors="tab:green", linewidths=0.4, alpha=0.5))
        if trajectory and sim.trajectory:
            traj = np.asarray(sim.trajectory)
            ax.plot(traj[:, 0], traj[:, 1], "-", color="tab:red", linewidth=1.0)
            ax.plot(traj[0, 0], traj[0, 1], "o", color="tab:green", markersize=4)
        ax.arrow(x, y, 0.25 * np.cos(th), 0.25 * np.sin(th), width=0.03, color="tab:red")
        ax.set_xlim(0, w * res)
        ax.set_ylim(h * res, 0)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        if title is None:
            title = (
                f"{sim.map_name or 'map'}: step {sim.steps}, explored {sim.explored_ratio():.1%}, "
                f"path {sim.path_length_m:.1f} m"
            )
        ax.set_title(title, fontsize=9)
        fig.tight_layout()
        fig.savefig(out, dpi=dpi)
    finally:
        plt.close(fig)
    return out
