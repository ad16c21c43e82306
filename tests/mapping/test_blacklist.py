"""The frontier blacklist (mapping.blacklist) and build_state's blocked cells."""

from __future__ import annotations

import numpy as np
import pytest

from frontier4d.errors import ConfigError
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.mapping import build_state
from frontier4d.mapping.blacklist import FrontierBlacklist


def _belief(h: int = 40, w: int = 40) -> np.ndarray:
    b = np.full((h, w), UNKNOWN, dtype=np.uint8)
    b[5:35, 5:20] = FREE
    return b


def test_radius_entry_covers_a_disc_not_the_group():
    bl = FrontierBlacklist((40, 40), 0.0625, radius_m=0.125)  # 2 cells
    assert bl.mask is None and bl.n_cells == 0
    group = np.array([[r, 19] for r in range(5, 35)])
    bl.add((20, 19), _belief(), group)
    # the disc of radius 2 cells: 13 cells, not the 30 of the group
    assert bl.n_cells == 13 and bl.n_entries == 1
    assert bl.mask[20, 19] and bl.mask[18, 19] and bl.mask[20, 21] and not bl.mask[17, 19]
    assert not bl.mask[5, 19]


def test_group_entry_covers_the_whole_group():
    bl = FrontierBlacklist((40, 40), 0.0625, radius_m=None)
    group = np.array([[r, 19] for r in range(5, 35)])
    bl.add((20, 19), _belief(), group)
    assert bl.n_cells == 30 and bl.mask[5, 19] and bl.mask[34, 19]
    with pytest.raises(ConfigError, match="group"):
        bl.add((20, 19), _belief())


def test_entry_is_retried_when_cells_near_it_become_known():
    b = _belief()
    bl = FrontierBlacklist((40, 40), 0.0625, radius_m=0.125, watch_m=0.25)  # watch window 4 cells
    bl.add((20, 19), b)
    assert not bl.refresh(b) and bl.n_cells == 13
    b2 = b.copy()
    b2[30:34, 30:34] = FREE  # far from the goal: no retry
    assert not bl.refresh(b2) and bl.n_cells == 13
    b3 = b2.copy()
    b3[20, 22] = OCCUPIED  # a new known cell 3 cells from the goal: retried
    assert bl.refresh(b3)
    assert bl.n_cells == 0 and bl.mask is None and bl.n_entries == 0


def test_noise_flipping_known_cells_is_no_change():
    b = _belief()
    bl = FrontierBlacklist((40, 40), 0.0625, radius_m=0.125, watch_m=0.25)
    bl.add((20, 18), b)
    b2 = b.copy()
    b2[20, 17] = OCCUPIED  # FREE -> OCCUPIED (laser noise): still the same known cells
    assert not bl.refresh(b2) and bl.n_cells == 13


def test_no_retry_keeps_entries():
    b = _belief()
    bl = FrontierBlacklist((40, 40), 0.0625, radius_m=0.125, watch_m=0.25, retry=False)
    bl.add((20, 19), b)
    b[20:24, 20:24] = FREE
    assert not bl.refresh(b) and bl.n_cells == 13


def test_stuck_point_blocks_cells_but_not_around_the_robot():
    bl = FrontierBlacklist((40, 40), 0.0625, radius_m=0.125)
    bl.add((20, 19), _belief(), stuck_at=((20, 12), 2.0, (20, 10)))
    blocked = bl.blocked
    assert blocked is not None and blocked[20, 13] and blocked[22, 12] and blocked[20, 14]
    assert not blocked[20, 11] and not blocked[20, 10]  # within 2 cells of the robot's cell


def test_bad_settings_are_config_errors():
    with pytest.raises(ConfigError, match="radius"):
        FrontierBlacklist((4, 4), 0.1, radius_m=-1.0)
    with pytest.raises(ConfigError, match="watch"):
        FrontierBlacklist((4, 4), 0.1, watch_m=float("nan"))


def _corridor_belief() -> np.ndarray:
    """Two parallel free corridors joined at both ends; unknown beyond the right end."""
    b = np.full((30, 60), OCCUPIED, dtype=np.uint8)
    b[5:9, 2:50] = FREE  # upper corridor
    b[20:24, 2:50] = FREE  # lower corridor
    b[5:24, 2:6] = FREE  # left joint
    b[5:24, 44:50] = FREE  # right joint
    b[5:24, 50:58] = UNKNOWN
    return b


def test_blocked_cells_reroute_the_paths():
    b = _corridor_belief()
    robot = (7, 10)
    free = build_state(b, robot, None, 0.1, robot_radius_m=0.0)
    block = np.zeros(b.shape, dtype=bool)
    block[5:9, 25:27] = True  # cut the upper corridor
    cut = build_state(b, robot, None, 0.1, robot_radius_m=0.0, blocked=block)
    goal = (7, 49)
    assert np.isfinite(cut.dist_cells[goal]) and cut.dist_cells[goal] > free.dist_cells[goal] + 20
    path = cut.path_to(*goal)
    assert not block[path[:, 0], path[:, 1]].any()
    # the robot's own neighbourhood is never blocked
    near = np.zeros(b.shape, dtype=bool)
    near[5:9, 8:13] = True
    s = build_state(b, robot, None, 0.1, robot_radius_m=0.0, blocked=near)
    assert s.source_rc == robot and np.isfinite(s.dist_cells[goal])
    with pytest.raises(ConfigError, match="blocked"):
        build_state(b, robot, None, 0.1, robot_radius_m=0.0, blocked=np.zeros((3, 3), dtype=bool))


def test_clear_blocks_lifts_the_blocks_and_keeps_the_cells():
    bl = FrontierBlacklist((40, 40), 0.0625, radius_m=0.125)
    bl.add((20, 19), _belief(), None, stuck_at=((20, 10), 2.0, (20, 5)))
    assert bl.blocked is not None and bl.blocked[20, 10]
    cells = bl.mask.copy()
    assert bl.clear_blocks()
    assert bl.blocked is None and np.array_equal(bl.mask, cells) and bl.n_entries == 1
    assert not bl.clear_blocks()
