"""Figures of the study tooling: the path / oracle ratio distribution per policy
(:func:`frontier4d.evaluation.oracle.ratio_table`) and decision time / memory against map size
(:mod:`frontier4d.evaluation.scalability`).

Drawn with matplotlib's object API on the Agg canvas (no pyplot state); each function writes one PNG and
returns its path.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from frontier4d.viz.common import save_figure


def plot_ratio_distribution(
    ratios: Mapping[str, Sequence[float]],
    out_path: str | Path,
    *,
    title: str = "Path length / oracle tour length (same start)",
) -> Path:
    """One box (with the individual ratios jittered over it) per policy; a dashed line at 1 (the oracle).

    Args:
        ratios: ``{policy: [path / oracle, ...]}`` pooled over maps (an empty list draws no box).
        out_path: PNG file to write.
    """
    policies = list(ratios)
    if not policies:
        raise ValueError("no policies to plot")
    fig = Figure(figsize=(max(4.0, 1.3 * len(policies) + 2), 3.8), layout="constrained")
    ax = fig.subplots()
    data = [np.asarray(ratios[p], dtype=float) for p in policies]
    pos = [i + 1 for i, d in enumerate(data) if d.size]
    if pos:
        ax.boxplot([d for d in data if d.size], positions=pos, widths=0.6, showmeans=True, showfliers=False)
        rng = np.random.default_rng(0)  # fixed jitter: the figure is reproducible
        for i, d in enumerate(data):
            if d.size:
                ax.scatter(i + 1 + rng.uniform(-0.18, 0.18, d.size), d, s=6, alpha=0.35, color="#1f77b4")
    ax.axhline(1.0, color="0.3", ls="--", lw=1)
    ax.set_xticks(
        range(1, len(policies) + 1), [f"{p}\n(n={d.size})" for p, d in zip(policies, data, strict=True)]
    )
    ax.set_ylabel("path / oracle")
    ax.set_title(title, fontsize=10)
    return save_figure(fig, out_path)


def plot_scalability(
    rows: Sequence[Mapping[str, float | str]],
    out_path: str | Path,
    *,
    title: str = "Decision cost against map size",
) -> Path:
    """Two panels against map cells (log-log): median decision time (state build, policy act and their
    sum, ms, log-log) and peak traced memory with the peak-RSS growth (MiB, linear), one line per
    policy.

    Args:
        rows: ``scalability.csv`` rows (keys ``policy``, ``cells``, ``state_ms_median``,
            ``act_ms_median``, ``decision_ms_median``, ``tracemalloc_peak_mib``, ``rss_growth_mib``).
        out_path: PNG file to write.
    """
    if not rows:
        raise ValueError("no scalability rows to plot")
    fig = Figure(figsize=(9.0, 3.8), layout="constrained")
    ax_t, ax_m = fig.subplots(1, 2)
    policies = list(dict.fromkeys(str(r["policy"]) for r in rows))
    for p in policies:
        rs = sorted((r for r in rows if str(r["policy"]) == p), key=lambda r: float(r["cells"]))
        cells = np.array([float(r["cells"]) for r in rs])
        series = (
            ("decision_ms_median", "-o", "decision"),
            ("state_ms_median", "--s", "state"),
            ("act_ms_median", ":^", "act"),
        )
        for key, style, label in series:
            ax_t.plot(cells, [float(r[key]) for r in rs], style, ms=4, label=f"{p}: {label}")
        ax_m.plot(
            cells, [float(r["tracemalloc_peak_mib"]) for r in rs], "-o", ms=4, label=f"{p}: tracemalloc peak"
        )
        ax_m.plot(cells, [float(r["rss_growth_mib"]) for r in rs], "--s", ms=4, label=f"{p}: RSS growth")
    ax_t.set_yscale("log")
    for ax in (ax_t, ax_m):  # memory on a linear axis: the RSS growth is often 0
        ax.set_xscale("log")
        ax.set_xlabel("map cells (H x W)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    ax_t.set_ylabel("median ms per decision")
    ax_m.set_ylabel("MiB")
    fig.suptitle(title, fontsize=10)
    return save_figure(fig, out_path)
