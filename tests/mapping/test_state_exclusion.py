"""State construction options: frontier exclusion (blacklisting)."""

from __future__ import annotations

import numpy as np
import pytest

from frontier4d.config import StateConfig
from frontier4d.errors import ConfigError
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.mapping import build_state


def test_excluded_frontier_cells_join_the_obstacle_set():
    b = np.full((30, 60), OCCUPIED, dtype=np.uint8)
    b[10:20, 5:55] = FREE
    b[10:20, 0:5] = UNKNOWN  # west frontier
    b[10:20, 55:60] = UNKNOWN  # east frontier
    full = build_state(b, (15, 30), None, 1 / 16, StateConfig(), 0.15)
    excl = np.zeros(b.shape, dtype=bool)
    excl[:, :30] = True
    part = build_state(b, (15, 30), None, 1 / 16, StateConfig(), 0.15, excluded_frontier=excl)
    assert full.n_frontier_groups == 2 and part.n_frontier_groups == 1
    assert (part.cells[: part.n_frontier, 1] > 30).all()
    assert part.n_points == full.n_points  # moved, not dropped
    assert (part.points[part.n_frontier :, 2] == 0).all()
    with pytest.raises(ConfigError, match="excluded_frontier"):
        build_state(b, (15, 30), None, 1 / 16, StateConfig(), 0.15, excluded_frontier=excl[:5])
