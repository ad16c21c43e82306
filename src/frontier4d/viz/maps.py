"""Drawing a ground-truth map (``frontier4d maps show``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_map(occ_map, out: str | Path, *, dpi: int = 100, title: str | None = None) -> Path:
    """Save ``occ_map`` (an :class:`~frontier4d.maps.occupancy.OccupancyMap`) as an image.

    Free cells are white, obstacles black, axes in metres (x along columns, y down the rows, as in
    :mod:`frontier4d.grid`); a start marker, when the format has one, is a red dot.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    h, w = occ_map.grid.shape
    res = occ_map.resolution_m
    fig_w = min(16.0, max(4.0, w / 40))
    fig, ax = plt.subplots(figsize=(fig_w, fig_w * h / w + 0.6))
    ax.imshow(
        np.where(occ_map.grid == 0, 1.0, 0.0),
        cmap="gray",
        vmin=0,
        vmax=1,
        extent=(0, w * res, h * res, 0),
        interpolation="antialiased",
    )
    if occ_map.start_cell is not None:
        r, c = occ_map.start_cell
        ax.plot((c + 0.5) * res, (r + 0.5) * res, "o", color="red", markersize=5)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(
        title if title is not None else f"{occ_map.name} ({h}x{w} cells, {res:.4g} m/cell)", fontsize=9
    )
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out
