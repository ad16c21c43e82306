"""The one map type every loader returns."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from frontier4d.config import is_positive_number
from frontier4d.errors import MapError

MAX_MAP_CELLS = 2**26
"""The most cells a map grid may have (8192 x 8192: 512 m square at 16 px/m; the largest map data
in use is under a million cells). The loaders and the generator check a grid's size before they allocate
it, so an absurd size is a MapError rather than a MemoryError."""


def check_map_size(h: float, w: float, where: str) -> None:
    """MapError naming ``where`` when an ``h x w`` grid would exceed :data:`MAX_MAP_CELLS`."""
    if not (float(h) * float(w) <= MAX_MAP_CELLS):
        raise MapError(
            f"{where}: the map would be {h:.0f} x {w:.0f} cells, more than the limit of {MAX_MAP_CELLS:,} "
            "cells (check its size and resolution)"
        )


@dataclass
class OccupancyMap:
    """A ground-truth occupancy grid at the simulator resolution.

    Args:
        grid: ``uint8 [H, W]``, ``1`` = obstacle, ``0`` = free (see :mod:`frontier4d.grid`).
        resolution_m: metres per cell (``1 / meter2pixel``; 1/16 m by default).
        origin_m: world ``(x, y)`` of the corner of cell ``(0, 0)`` (the ROS ``origin``); metadata only,
            the simulator works in the grid's own metric frame.
        name: short identifier (HouseExpo id, file stem, ``generated-7``).
        source: the file path or spec the map came from.
        start_cell: ``(row, col)`` start marker when the format carries one (DungeonMaps 208 block).
        metadata: free-form extra information (format, original size, ...).
    """

    grid: np.ndarray
    resolution_m: float
    origin_m: tuple[float, float] = (0.0, 0.0)
    name: str = ""
    source: str = ""
    start_cell: tuple[int, int] | None = None
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        where = self.source or self.name or "map"
        try:
            grid = np.asarray(self.grid)
        except ValueError:  # ragged nested lists
            raise MapError(f"{where}: grid must be a non-empty 2-D array (rows of equal length)") from None
        if grid.ndim != 2 or grid.shape[0] < 1 or grid.shape[1] < 1:
            raise MapError(f"{where}: grid must be a non-empty 2-D array, got shape {grid.shape}")
        if not is_positive_number(self.resolution_m):
            raise MapError(
                f"{where}: resolution must be a positive number of metres per cell, got {self.resolution_m!r}"
            )
        grid = (grid != 0).astype(np.uint8)
        if not (grid == 0).any():
            raise MapError(f"{where}: the map has no free space")
        self.grid = np.ascontiguousarray(grid)

    @property
    def shape(self) -> tuple[int, int]:
        return self.grid.shape  # type: ignore[return-value]

    @property
    def free_area_m2(self) -> float:
        return float((self.grid == 0).sum()) * self.resolution_m**2

    def __repr__(self) -> str:
        h, w = self.shape
        return f"OccupancyMap(name={self.name!r}, {h}x{w} cells, {self.resolution_m:.4f} m/cell)"
