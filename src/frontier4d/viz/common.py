"""Helpers shared by the figure modules on matplotlib's object API (``viz.eval``, ``viz.scalability``)."""

from __future__ import annotations

from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def save_figure(fig: Figure, out_path: str | Path) -> Path:
    """Write ``fig`` (a :class:`~matplotlib.figure.Figure`, no pyplot state) as a 130-dpi PNG on the Agg
    canvas, creating the parent folder; returns the path written."""
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(out, dpi=130)
    return out
