"""Figures of an evaluation run (paper Sec. V-B): path-length box plots, trajectories with decision
points, explored ratio against path length.

Drawn with matplotlib's object API on the Agg canvas (no pyplot state, safe in worker processes and
headless machines). Each function writes one PNG and returns its path.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

from frontier4d.viz.common import save_figure

START_COLOR = "#ff2a2a"  # paper Fig. 8: bright red start ...
END_COLOR = "#6b0000"  # ... dark red end
PATH_COLOR = "#1f77b4"
_MAP_CMAP = ListedColormap(["#ffffff", "#3a3a3a"])  # ground truth 0 = free (white), 1 = obstacle (grey)


def plot_path_boxplot(
    paths: Mapping[str, Mapping[str, Sequence[float]]],
    out_path: str | Path,
    *,
    success_rates: Mapping[str, Mapping[str, float]] | None = None,
    title: str = "Path length when 95% explored",
) -> Path:
    """One panel per map, one box per policy, of the path lengths (m) at 95% explored (paper Fig. 6).

    Args:
        paths: ``{map: {policy: [path_m, ...]}}`` (successful episodes; an empty list draws no box).
        out_path: PNG file to write.
        success_rates: optional ``{map: {policy: rate}}``; rates below 1 are printed under the labels.
    """
    maps = list(paths)
    if not maps:
        raise ValueError("no maps to plot")
    fig = Figure(figsize=(max(4.0, 3.2 * len(maps)), 3.8), layout="constrained")
    axes = fig.subplots(1, len(maps), squeeze=False)[0]
    for ax, m in zip(axes, maps, strict=True):
        policies = list(paths[m])
        data = [np.asarray(paths[m][p], dtype=float) for p in policies]
        positions = [i + 1 for i, d in enumerate(data) if d.size]
        if positions:
            ax.boxplot([d for d in data if d.size], positions=positions, widths=0.6, showmeans=True)
        else:
            ax.text(
                0.5,
                0.5,
                "no episode\nreached the goal",
                ha="center",
                va="center",
                transform=ax.transAxes,
                color="0.4",
            )
            ax.set_yticks([])
        labels = []
        for p in policies:
            rate = (success_rates or {}).get(m, {}).get(p)
            labels.append(p if rate is None or rate >= 1 else f"{p}\n({100 * rate:.0f}% ok)")
        ax.set_xticks(range(1, len(policies) + 1), labels, rotation=30, ha="right")
        ax.set_xlim(0.4, len(policies) + 0.6)
        ax.set_title(m if len(m) <= 18 else m[:8] + "…" + m[-6:], fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("path length (m)")
    fig.suptitle(title, fontsize=10)
    return save_figure(fig, out_path)


def plot_trajectories(
    grid: np.ndarray,
    resolution_m: float,
    traces: Mapping[str, Mapping[str, np.ndarray]],
    out_path: str | Path,
    *,
    title: str = "",
) -> Path:
    """Each policy's path on the map from the same start (paper Fig. 8).

    The trajectory is a line; decision points are green, light at the first decision and darker with
    every later one; the start is bright red and the end dark red.

    Args:
        grid: ground truth ``uint8 [H, W]`` (1 = obstacle), unpadded.
        resolution_m: metres per cell; the axes are the map's metric frame (x along columns, y along rows,
            y pointing down as in the image).
        traces: ``{policy: {"trajectory": [T, 3], "decision_points": [D, 2]}}`` in that frame.
        out_path: PNG file to write.
    """
    policies = list(traces)
    if not policies:
        raise ValueError("no trajectories to plot")
    h, w = np.asarray(grid).shape
    extent = (0.0, w * resolution_m, h * resolution_m, 0.0)
    ncol = min(len(policies), 3)
    nrow = -(-len(policies) // ncol)
    aspect = h / max(w, 1)
    fig = Figure(figsize=(3.6 * ncol, 3.6 * nrow * aspect + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
    greens = matplotlib.colormaps["Greens"]
    for ax, p in zip(axes[: len(policies)], policies, strict=True):
        ax.imshow(np.asarray(grid), cmap=_MAP_CMAP, vmin=0, vmax=1, extent=extent, interpolation="nearest")
        traj = np.asarray(traces[p].get("trajectory", np.zeros((0, 3))), dtype=float).reshape(-1, 3)
        dec = np.asarray(traces[p].get("decision_points", np.zeros((0, 2))), dtype=float).reshape(-1, 2)
        if len(traj):
            ax.plot(traj[:, 0], traj[:, 1], color=PATH_COLOR, lw=0.9, alpha=0.85)
        if len(dec):
            shade = np.linspace(0.35, 1.0, len(dec)) if len(dec) > 1 else np.array([0.35])
            ax.scatter(dec[:, 0], dec[:, 1], c=greens(shade), s=14, zorder=3, edgecolors="none")
        if len(traj):
            ax.scatter([traj[0, 0]], [traj[0, 1]], color=START_COLOR, s=40, zorder=4, label="start")
            ax.scatter([traj[-1, 0]], [traj[-1, 1]], color=END_COLOR, s=40, marker="s", zorder=4, label="end")
        ax.set_title(p, fontsize=9)
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
        ax.set_xticks([])
        ax.set_yticks([])
    for ax in axes[len(policies) :]:
        ax.set_axis_off()
    if title:
        fig.suptitle(title, fontsize=10)
    return save_figure(fig, out_path)


def plot_explored_curves(
    curves: Mapping[str, np.ndarray],
    out_path: str | Path,
    *,
    goal: float = 0.95,
    title: str = "",
) -> Path:
    """Explored ratio against path length, one line per policy (paper Fig. 9).

    Args:
        curves: ``{policy: [K, 2]}`` rows of (path_length_m, explored_ratio).
        out_path: PNG file to write.
        goal: the explored-ratio goal, drawn as a dashed line.
    """
    if not curves:
        raise ValueError("no curves to plot")
    fig = Figure(figsize=(5.5, 3.6), layout="constrained")
    ax = fig.subplots()
    for p, c in curves.items():
        c = np.asarray(c, dtype=float).reshape(-1, 2)
        if len(c):
            ax.plot(c[:, 0], c[:, 1], lw=1.2, label=p)
    ax.axhline(goal, color="0.4", ls="--", lw=0.8)
    ax.set_xlabel("path length (m)")
    ax.set_ylabel("explored ratio")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    if title:
        ax.set_title(title, fontsize=10)
    return save_figure(fig, out_path)
