"""Small hand-made maps for the simulator tests (1/16 m cells, 1 = obstacle)."""

from __future__ import annotations

import numpy as np
import pytest

from frontier4d.maps.occupancy import OccupancyMap

RES = 1.0 / 16


@pytest.fixture
def corridor_map() -> OccupancyMap:
    """A closed corridor, 5 free rows (1..5) x 150 free cols (1..150), between 1-px walls (rows 0 and 6,
    cols 0 and 151), with a second, unconnected corridor (rows 7..10) right behind the lower thin wall."""
    g = np.zeros((11, 152), dtype=np.uint8)
    g[0] = 1
    g[6] = 1
    g[:, 0] = 1
    g[:, 151] = 1
    return OccupancyMap(g, RES, name="corridor")


@pytest.fixture
def two_rooms_map() -> OccupancyMap:
    """Rooms A (rows 1..24, cols 1..25) and B (rows 1..24, cols 27..51) split by a wall at col 26 with an
    8-cell door (rows 9..16)."""
    g = np.zeros((26, 53), dtype=np.uint8)
    g[0] = g[-1] = 1
    g[:, 0] = g[:, -1] = 1
    g[:, 26] = 1
    g[9:17, 26] = 0
    return OccupancyMap(g, RES, name="two-rooms")


@pytest.fixture
def diagonal_map() -> OccupancyMap:
    """A 40x40 square cut by a staircase wall of corner-touching cells (i, i): free above (col > row) and
    below (col < row) the diagonal, which only touch through the wall's corners."""
    g = np.zeros((40, 40), dtype=np.uint8)
    g[np.arange(40), np.arange(40)] = 1
    return OccupancyMap(g, RES, name="diagonal")
