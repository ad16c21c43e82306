"""Issue 27, item 1: on a real SLAM map one stuck decision must not end exploration."""

from __future__ import annotations

import pytest

from frontier4d.config import EnvConfig
from frontier4d.env.explore import ExploreEnv
from frontier4d.maps import load_map


def _greedy_episode(occ, config: EnvConfig, seed: int) -> tuple[dict, list[str]]:
    env = ExploreEnv(maps=[occ], config=config)
    obs, info = env.reset(seed=seed)
    ends: list[str] = []
    term = trunc = False
    while not (term or trunc):
        a = int(obs["points"][: info["n_frontier_points"], 3].argmin())
        obs, _, term, trunc, info = env.step(a)
        ends.append(info["decision_end"])
    return info, ends


@pytest.mark.data
@pytest.mark.slow
def test_stuck_decisions_do_not_end_exploration_on_a_real_slam_map(data_dir):
    """brsu-c069 (a real robot's map: furniture speckle, ragged walls), greedy, episode seed 1. With the
    rule before (a failed goal blacklists its whole frontier group, for good) the stuck decisions in the
    furniture remove the frontier of the rest of the lab and the episode ends at 60% explored; with the
    cell blacklist (retried when the map near it changes, the stuck passage blocked) it explores all
    the robot can see (88%; the rest is seen only through gaps too narrow for the robot)."""
    occ = load_map(str(data_dir / "real_slam/brsu-c069/map.yaml"))
    base = EnvConfig(max_points=32768, max_decisions=1000)
    old = EnvConfig(
        max_points=32768,
        max_decisions=1000,
        blacklist_radius_m=None,
        blacklist_retry=False,
        blacklist_block_m=None,
    )
    info_old, ends_old = _greedy_episode(occ, old, seed=1)
    assert "stuck" in ends_old and info_old["explored_ratio"] < 0.7 and info_old["n_frontier_points"] == 0
    info_new, ends_new = _greedy_episode(occ, base, seed=1)
    assert "stuck" in ends_new
    assert info_new["explored_ratio"] > 0.85
