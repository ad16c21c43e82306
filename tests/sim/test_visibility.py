"""Observable free cells (mapping.visibility) and the simulator's explorable definitions."""

from __future__ import annotations

import numpy as np
import pytest

from frontier4d.config import EnvConfig, SimConfig
from frontier4d.errors import ConfigError
from frontier4d.maps import OccupancyMap
from frontier4d.sim import Simulator
from frontier4d.sim.visibility import (
    cached_observable_cells,
    cspace_boundary,
    observable_cells,
    visibility_sets,
)


def _room_with_hidden_pocket() -> OccupancyMap:
    """A 3 x 3 m room; through its right wall a 0.125 m (2-cell) slit, too narrow for the 0.3 m robot,
    into a long 4 m corridor: the laser (2 m) sees the corridor's first metres through the slit from the
    room, never its far end."""
    g = np.ones((60, 140), dtype=np.uint8)
    g[5:53, 5:53] = 0  # room, 48 x 48 cells = 3 m
    g[28:30, 53:56] = 0  # the slit through the wall (2 cells high, 3 long)
    g[20:38, 56:130] = 0  # corridor behind it, 18 cells = 1.1 m wide, 74 cells = 4.6 m long
    return OccupancyMap(g, 0.0625, name="pocket")


def test_cspace_boundary_is_the_ring():
    cs = np.zeros((7, 7), dtype=bool)
    cs[1:6, 1:6] = True
    ring = cspace_boundary(cs)
    assert ring.sum() == 16 and not ring[3, 3] and ring[1, 1] and ring[5, 3]


def test_observable_cells_exclude_what_no_reachable_pose_sees():
    cfg = SimConfig(explorable="observable", laser_noise_sigma_m=0.0)
    sim = Simulator(_room_with_hidden_pocket(), cfg, np.random.default_rng(0))
    sim.reset(start_pose=(1.5, 1.5, 0.0))
    pad = sim.pad_cells
    obs, reach = sim.explorable, sim.reachable_free
    assert reach.sum() > obs.sum()
    # the whole room is observable
    assert obs[5 + pad : 53 + pad, 5 + pad : 53 + pad].all()
    # the corridor's near part is seen through the slit, its far end (> 2 m from any room pose) is not
    assert obs[28 + pad, 60 + pad] and not obs[28 + pad, 125 + pad]
    assert reach[28 + pad, 125 + pad]
    # with an 8 m laser the far end is seen through the slit as well
    far = SimConfig(explorable="observable", laser_range_m=8.0)
    sim8 = Simulator(_room_with_hidden_pocket(), far, np.random.default_rng(0))
    sim8.reset(start_pose=(1.5, 1.5, 0.0))
    assert sim8.explorable[28 + pad, 125 + pad]


def test_observable_is_the_union_of_the_visibility_sets():
    """Boundary viewpoints see what every C-space cell sees, up to the rays' discretisation (8 of 2708
    cells here, at the laser's range limit through the slit), never more."""
    occ = _room_with_hidden_pocket()
    cfg = SimConfig(explorable="observable")
    sim = Simulator(occ, cfg, np.random.default_rng(0))
    sim.reset(start_pose=(1.5, 1.5, 0.0))
    free = sim.reachable_free
    r, c = sim.robot_cell
    cs = sim._cs_labels == sim._cs_labels[r, c]
    n_ids = int(free.sum())
    reach_id = np.full(free.shape, -1, dtype=np.int32)
    reach_id[free] = np.arange(n_ids, dtype=np.int32)
    indptr, ids = visibility_sets(sim.gt, reach_id, np.argwhere(cs), cfg, n_ids)
    union = np.zeros(free.shape, dtype=bool)
    union[free] = np.isin(np.arange(n_ids), ids)
    every = union | (free & cs)
    boundary = observable_cells(sim.gt, free, cs, cfg)
    assert not (boundary & ~every).any()
    assert (every & ~boundary).sum() <= 0.005 * every.sum()


def test_default_definition_is_the_paper_one_and_unchanged():
    occ = _room_with_hidden_pocket()
    a = Simulator(occ, SimConfig(), np.random.default_rng(3))
    a.reset()
    assert a.explorable is a.reachable_free
    b = Simulator(occ, SimConfig(explorable="observable"), np.random.default_rng(3))
    b.reset()
    assert np.array_equal(a.belief, b.belief)  # same start and scans: only the ratio's cells differ
    known_a = (a.belief == 0) & a.reachable_free
    known_b = (b.belief == 0) & b.explorable
    assert a.explored_ratio() == pytest.approx(known_a.sum() / a.reachable_free.sum())
    assert b.explored_ratio() == pytest.approx(known_b.sum() / b.explorable.sum())
    assert b.explored_ratio() > a.explored_ratio()


def test_cache_returns_the_same_read_only_mask():
    occ = _room_with_hidden_pocket()
    cfg = SimConfig(explorable="observable")
    s1 = Simulator(occ, cfg, np.random.default_rng(0))
    s1.reset(start_pose=(1.5, 1.5, 0.0))
    s2 = Simulator(occ, cfg, np.random.default_rng(1))
    s2.reset(start_pose=(2.0, 1.0, 1.0))
    assert s1.explorable is s2.explorable and not s1.explorable.flags.writeable
    r, c = s1.robot_cell
    cs = s1._cs_labels == s1._cs_labels[r, c]
    again = cached_observable_cells(s1.gt, s1.reachable_free, cs, cfg)
    assert again is s1.explorable


def test_unknown_definition_is_a_config_error():
    with pytest.raises(ConfigError, match="explorable"):
        SimConfig(explorable="visible").validate()
    from frontier4d.overrides import override

    with pytest.raises(ConfigError, match="explorable"):
        override(EnvConfig(), ["sim.explorable=all"])


def test_nearby_drops_what_is_seen_only_through_a_gap_narrower_than_the_robot():
    """An 8 m laser sees the corridor behind the slit (observable); nearby keeps the room and the slit's
    mouth, not the corridor beyond two robot radii of any pose the robot can reach."""
    occ = _room_with_hidden_pocket()
    pad = 1
    obs = Simulator(occ, SimConfig(explorable="observable", laser_range_m=8.0), np.random.default_rng(0))
    obs.reset(start_pose=(1.5, 1.5, 0.0))
    near = Simulator(occ, SimConfig(explorable="nearby", laser_range_m=8.0), np.random.default_rng(0))
    near.reset(start_pose=(1.5, 1.5, 0.0))
    assert not (near.explorable & ~obs.explorable).any()
    assert near.explorable[5 + pad : 53 + pad, 5 + pad : 53 + pad].all()  # the room, corners included
    assert obs.explorable[28 + pad, 125 + pad] and not near.explorable[28 + pad, 125 + pad]
    assert not near.explorable[28 + pad, 60 + pad]  # 0.25 m into the corridor: more than 0.3 m from C-space
    assert near.explorable.flags.writeable is False
    # the cache keeps the two definitions apart
    again = Simulator(occ, SimConfig(explorable="observable", laser_range_m=8.0), np.random.default_rng(0))
    again.reset(start_pose=(1.5, 1.5, 0.0))
    assert again.explorable is obs.explorable


@pytest.mark.data
@pytest.mark.slow
def test_a_long_lidar_reaches_the_nearby_goal_on_brsu(data_dir):
    """brsu-c069, greedy, a 360-degree 8 m lidar, EnvConfig.real_map's frontier rules, episode seed 0:
    with success counted on the observable cells the episode ends with no frontier at 92% (a wedge of
    the next room seen through a wall gap narrower than the robot: 7% of the observable cells, visible
    only from the few poses on the gap's axis); counted on the nearby cells it reaches the goal."""
    import dataclasses

    from frontier4d.env.explore import ExploreEnv
    from frontier4d.evaluation.real_buildings import sensor_env
    from frontier4d.maps import load_map

    occ = load_map(str(data_dir / "real_slam/brsu-c069/map.yaml"))
    out = {}
    for kind in ("observable", "nearby"):
        cfg = sensor_env(360.0, 8.0)
        cfg = dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, explorable=kind))
        env = ExploreEnv(maps=[occ], config=cfg)
        obs, info = env.reset(seed=0)
        term = trunc = False
        while not (term or trunc):
            obs, _, term, trunc, info = env.step(int(obs["points"][: info["n_frontier_points"], 3].argmin()))
        out[kind] = (info["explored_ratio"], info["n_frontier_points"])
    assert out["observable"][0] < 0.93 and out["observable"][1] == 0
    assert out["nearby"][0] >= 0.95
