"""Fixtures of the robot tests: maps saved mid-exploration from the simulator (OccupancyGrids at
0.05 m with a SLAM-like origin) and a closed room."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="session")
def snapshots():
    """A generated floor plan after the start scan and after each of 6 greedy decisions (0.05 m, origin
    (-8, -8) shifted as a SLAM map's)."""
    from frontier4d.robot.simmap import explore_snapshots

    return explore_snapshots("generated:3", 6, seed=1, offset_xy=(-8.0, -8.0))


@pytest.fixture
def closed_room() -> np.ndarray:
    """A 3 m x 2 m room at 0.05 m, all known: walls (100) around free cells (0), no unknown cell."""
    g = np.full((44, 64), 100, dtype=np.int8)
    g[2:-2, 2:-2] = 0
    return g
