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


@pytest.mark.data
@pytest.mark.slow
def test_the_paper_protocol_failure_on_c4febc84_is_gone(data_dir):
    """HouseExpo c4febc84, greedy, trial 29 of the committed paper-protocol run (docs/results/houseexpo4,
    env seed 4101719112, start 5.34375, 5.21875, 0.871 rad): the rule before blacklisted the frontier of
    the room behind a 0.375 m gap after 3 stuck decisions and ended at 40.6% explored; the cell blacklist
    with retries reaches 95%."""
    from frontier4d.policies import make_policy

    occ = load_map(str(data_dir / "houseexpo/png_100ppm/c4febc84d0497ead45859309bd66ac6a.png"))
    start = {"map": occ, "start_pose": (5.34375, 5.21875, 0.8711621984024509)}
    old = EnvConfig(blacklist_radius_m=None, blacklist_retry=False, blacklist_block_m=None)
    explored = {}
    for name, cfg in (("old", old), ("new", EnvConfig())):
        env = ExploreEnv(maps=[occ], config=cfg)
        obs, info = env.reset(seed=4101719112, options=start)
        policy = make_policy("greedy")
        policy.reset(env, seed=2193457098)
        term = trunc = False
        while not (term or trunc):
            obs, _, term, trunc, info = env.step(policy.act(obs))
        explored[name] = info["explored_ratio"]
    assert explored["old"] == pytest.approx(0.406, abs=0.001)
    assert explored["new"] >= 0.95
