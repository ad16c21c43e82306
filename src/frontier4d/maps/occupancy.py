"""The one map type every loader returns."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from frontier4d.config import is_positive_number
from frontier4d.errors import MapError

MAX_MAP_CELLS = 2**26
"""The most cells a map grid may have (8192 x 8192: 512 m square at 16 px/m; the largest map data
in use is under a million cells). The loaders and the generator check a grid's size before they allocate
it, so an absurd size is a MapError rather than a MemoryError."""


ROBOT_RADIUS_M = 0.15
"""Radius of the robot disc the maps are made for (``SimConfig.robot_radius_m``, paper Table 1)."""

MIN_METER2PIXEL = 1.0
"""The coarsest resolution a map may be loaded or generated at: one cell per metre. It does not depend
on the robot (``--env sim.robot_radius_m`` may be larger than the default 0.15 m); it only refuses
resolutions no simulation can use (a house in 2 x 2 cells). Real data is used at 16 cells per metre
(paper Table 1)."""


def format_count(v: float) -> str:
    """A cell count for a message: digits up to a billion, ``1.25e+300`` beyond (never 300 digits)."""
    v = float(v)
    return f"{v:.0f}" if abs(v) < 1e9 else f"{v:.3g}"


def check_map_size(h: float, w: float, where: str, at: str = "") -> None:
    """MapError naming ``where`` when an ``h x w`` grid would exceed :data:`MAX_MAP_CELLS`.

    ``at`` (e.g. ``"1e-08 m/cell"``) names the resolution that gives that size; an infinite size (the
    resolution overflows the arithmetic) is reported as such, never as ``inf x inf``.
    """
    h, w = float(h), float(w)
    if h * w <= MAX_MAP_CELLS:
        return
    check = f"at {at}; check its size and resolution" if at else "check its size and resolution"
    if not (math.isfinite(h) and math.isfinite(w)):
        raise MapError(
            f"{where}: the map's size in cells overflows, far more than the limit of {MAX_MAP_CELLS:,} cells "
            f"({check})"
        )
    raise MapError(
        f"{where}: the map would be {format_count(h)} x {format_count(w)} cells, more than the limit of "
        f"{MAX_MAP_CELLS:,} cells ({check})"
    )


def shown_number(v: object) -> str:
    """``v`` for a message: ``repr``, except an integer of more than 15 digits (``a 400-digit integer``)."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) > 10**15:
        return f"a {len(str(abs(v)))}-digit integer"
    return repr(v)


def check_meter2pixel(meter2pixel: float, where: str) -> float:
    """``meter2pixel`` as a float if it is a finite number of at least :data:`MIN_METER2PIXEL`, else a
    MapError naming ``where`` and the flag (``--meter2pixel`` on the command line)."""
    if not is_positive_number(meter2pixel):
        raise MapError(
            f"{where}: --meter2pixel / meter2pixel must be a positive number, got {shown_number(meter2pixel)}"
        )
    m2p = float(meter2pixel)
    if m2p < MIN_METER2PIXEL:
        cell = f"{1 / m2p:g} m" if 1 / m2p < math.inf else "over 1e308 m"
        raise MapError(
            f"{where}: meter2pixel {m2p:g} (--meter2pixel, --env sim.meter2pixel) is too coarse: a cell "
            f"would be {cell} wide; use at least {MIN_METER2PIXEL:g} cell per metre (default 16)"
        )
    return m2p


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
        try:
            return float((self.grid == 0).sum()) * self.resolution_m**2
        except OverflowError:  # cells of more than 1e154 m
            return math.inf

    def __repr__(self) -> str:
        h, w = self.shape
        return f"OccupancyMap(name={self.name!r}, {h}x{w} cells, {self.resolution_m:.4f} m/cell)"
