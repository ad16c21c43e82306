"""Frontiers worth a detour (mapping.frontier_filter through build_state's StateConfig)."""

from __future__ import annotations

import numpy as np
import pytest

from frontier4d.config import EnvConfig, StateConfig
from frontier4d.errors import ConfigError
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.mapping import build_state


def _room() -> np.ndarray:
    """A walled room (0.1 m cells); a one-cell unknown pocket in its top wall (closed behind), and a
    one-cell unknown doorway in its bottom wall onto the unknown outside."""
    b = np.full((40, 40), UNKNOWN, dtype=np.uint8)
    b[4:27, 4:27] = OCCUPIED
    b[5:26, 5:26] = FREE
    b[3, 9:12] = OCCUPIED  # the wall is two cells thick above the pocket
    b[4, 10] = UNKNOWN  # the pocket
    b[26, 15] = UNKNOWN  # the doorway
    return b


def _groups(state) -> list[set[tuple[int, int]]]:
    cells = [tuple(map(int, rc)) for rc in state.frontier_cells]
    return [
        {c for c, g in zip(cells, state.frontier_groups, strict=True) if g == k}
        for k in range(state.n_frontier_groups)
    ]


def test_default_keeps_every_frontier_group():
    s = build_state(_room(), (15, 15), None, 0.1, robot_radius_m=0.0)
    groups = _groups(s)
    assert {(5, 9), (5, 10), (5, 11)} in groups and {(25, 14), (25, 15), (25, 16)} in groups
    assert s.n_frontier_groups == 2


def test_sliver_in_a_wall_is_dropped_a_small_doorway_kept():
    cfg = StateConfig(sliver_max_cells=3)
    s = build_state(_room(), (15, 15), None, 0.1, cfg, robot_radius_m=0.0)
    assert _groups(s) == [{(25, 14), (25, 15), (25, 16)}]
    # the pocket's cells are obstacle points now (b = 0)
    rows = {tuple(map(int, rc)) for rc in s.cells[s.n_frontier :]}
    assert (5, 10) in rows
    # a pocket of 10 cells or more (0.1 m^2 at 0.1 m cells) is information worth the detour
    b = _room()
    b[0:4, 9:12] = UNKNOWN
    b[0, 8:13] = OCCUPIED
    b[1:4, 8] = OCCUPIED
    b[1:4, 12] = OCCUPIED
    big = build_state(b, (15, 15), None, 0.1, cfg, robot_radius_m=0.0)
    assert big.n_frontier_groups == 2


def test_minimum_size_drops_every_small_group():
    cfg = StateConfig(min_frontier_cells=4)
    s = build_state(_room(), (15, 15), None, 0.1, cfg, robot_radius_m=0.0)
    assert s.n_frontier == 0 and s.n_frontier_groups == 0


def test_bad_filter_settings_are_config_errors():
    with pytest.raises(ConfigError, match="min_frontier_cells"):
        EnvConfig(state=StateConfig(min_frontier_cells=0)).validate()
    with pytest.raises(ConfigError, match="sliver_max_cells"):
        EnvConfig(state=StateConfig(sliver_max_cells=-1)).validate()
    with pytest.raises(ConfigError, match="sliver_min_gain_m2"):
        EnvConfig(state=StateConfig(sliver_min_gain_m2=float("nan"))).validate()


def test_real_map_preset_turns_the_rules_on_and_takes_overrides():
    cfg = EnvConfig.real_map()
    assert cfg.sim.explorable == "nearby" and cfg.state.sliver_max_cells > 0 and cfg.nav.lattice_escape
    assert cfg.state.min_frontier_cells > 1 and cfg.max_points == 32768
    assert EnvConfig.real_map(max_decisions=10).max_decisions == 10
    assert EnvConfig().state == StateConfig() and EnvConfig().sim.explorable == "reachable"
