"""The path tracker's lattice escape (planning.follower rule 4, NavConfig.lattice_escape) on a real map."""

from __future__ import annotations

import dataclasses

import pytest

from frontier4d.config import EnvConfig, NavConfig
from frontier4d.env.explore import ExploreEnv
from frontier4d.maps import load_map


def test_off_by_default_and_on_for_real_maps():
    assert NavConfig().lattice_escape is False
    assert EnvConfig.real_map().nav.lattice_escape is True


@pytest.mark.data
@pytest.mark.slow
def test_the_escape_threads_a_one_cell_channel_on_brsu(data_dir):
    """brsu-c069, greedy, episode seed 8 (--env max_points=32768): the robot drives into a pocket among
    the furniture whose two ways out are C-space channels one cell wide. The paper's tracker gets stuck
    in both, the blocks put there shut it in, and the episode ends at 83% explored with frontiers left
    beyond them; with the lattice escape no decision gets stuck and it explores all the robot can see
    (88% of the reachable free cells, as from the other starts)."""
    occ = load_map(str(data_dir / "real_slam/brsu-c069/map.yaml"))
    base = EnvConfig(max_points=32768, max_decisions=1000)
    out = {}
    for on in (False, True):
        cfg = dataclasses.replace(base, nav=NavConfig(lattice_escape=on))
        env = ExploreEnv(maps=[occ], config=cfg)
        obs, info = env.reset(seed=8)
        ends = []
        term = trunc = False
        while not (term or trunc):
            obs, _, term, trunc, info = env.step(int(obs["points"][: info["n_frontier_points"], 3].argmin()))
            ends.append(info["decision_end"])
        out[on] = (info["explored_ratio"], ends)
    assert "stuck" in out[False][1] and out[False][0] < 0.86
    assert "stuck" not in out[True][1] and out[True][0] > 0.87
