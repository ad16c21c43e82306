"""Classical baselines: greedy's nearest frontier, the cost method's Eq. 6 trade-off, registry."""

from __future__ import annotations

import numpy as np
import pytest

from frontier4d.config import EnvConfig
from frontier4d.env import ExploreEnv
from frontier4d.errors import ConfigError
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.maps import OccupancyMap
from frontier4d.policies import available_policies, make_policy
from frontier4d.policies.classic import choose_by_cost, information_gain


def corridor_two_ends() -> OccupancyMap:
    """A 0.75 m wide corridor from x = 0.125 m to x = 12.375 m (1/16 m cells)."""
    g = np.ones((20, 200), dtype=np.uint8)
    g[4:16, 2:198] = 0
    return OccupancyMap(g, 1 / 16, name="corridor")


def test_registry_and_unknown_name():
    assert {"random", "greedy", "cost"} <= set(available_policies())
    with pytest.raises(ConfigError, match="unknown policy 'nope'"):
        make_policy("nope")


@pytest.mark.parametrize(
    ("name", "kwargs", "match"),
    [
        ("greedy", {"bogus": 1}, "policy 'greedy' has no option.s. bogus; its options: none"),
        ("random", {"bogus": 1}, "policy 'random' has no option.s. bogus; its options: seed"),
        (
            "dgcnn",
            {"bogus": 1, "zz": 2},
            r"policy 'dgcnn' has no option.s. bogus, zz; its options: .*checkpoint",
        ),
        ("random", {"seed": "x"}, "policy 'random' with {'seed': 'x'}: "),
    ],
)
def test_policy_options_are_checked(name, kwargs, match):
    with pytest.raises(ConfigError, match=match):
        make_policy(name, **kwargs)


def test_greedy_picks_the_nearest_frontier():
    env = ExploreEnv(maps=[corridor_two_ends()], config=EnvConfig(max_points=4096))
    greedy = make_policy("greedy")
    # 5 m from the west end both corridor ends are out of the 2 m laser range: two frontiers.
    obs, info = env.reset(seed=0, options={"start_pose": (5.0, 0.625, 0.0)})
    nf = info["n_frontier_points"]
    cols = env.state.cells[:nf, 1]
    assert (cols < env.sim.robot_cell[1]).any() and (cols > env.sim.robot_cell[1]).any()
    a = greedy.act(obs)
    assert obs["points"][a, 3] == obs["points"][:nf, 3].min()
    # 1.2 m from the west end that end is fully seen after the scan: the only frontier is east.
    obs, info = env.reset(seed=0, options={"start_pose": (1.2, 0.625, 0.0)})
    nf = info["n_frontier_points"]
    a = greedy.act(obs)
    assert env.state.cells[a, 1] > env.sim.robot_cell[1]
    assert obs["points"][a, 3] == obs["points"][:nf, 3].min()


def test_choose_by_cost_follows_eq6():
    d = np.array([1.0, 4.0, 2.0])
    g = np.array([10.0, 100.0, 30.0])
    best0, _ = choose_by_cost(d, g, 0.0)  # w = 0: information gain only
    best1, _ = choose_by_cost(d, g, 1.0)  # w = 1: distance only
    assert best0 == 1 and best1 == 0
    _, cost = choose_by_cost(d, g, 0.5)
    np.testing.assert_allclose(cost, 0.5 * d / 4.0 + 0.5 * (1 - g / 100.0))


def test_cost_policy_choice_moves_with_w():
    """A near frontier facing a small unknown pocket vs. a far one facing a big unknown hall (a hand-made
    belief map): w = 1 (distance only) must pick the near one, w = 0 (gain only) the far one."""
    from types import SimpleNamespace

    from frontier4d.config import StateConfig
    from frontier4d.mapping import build_state

    b = np.full((60, 170), OCCUPIED, dtype=np.uint8)
    b[25:35, 10:120] = FREE  # known corridor
    b[25:35, 5:10] = UNKNOWN  # small pocket at the west end (closed by the wall at col 4)
    b[0:60, 120:170] = UNKNOWN  # big unknown hall to the east
    state = build_state(b, (30, 30), None, 1 / 16, StateConfig(), 0.15)
    nf = state.n_frontier
    assert nf > 0
    sim = SimpleNamespace(belief=b, resolution_m=1 / 16, config=EnvConfig().sim)  # the episode's laser
    env = SimpleNamespace(state=state, sim=sim, config=EnvConfig())
    env.unwrapped = env
    obs = {
        "points": state.points,
        "frontier_mask": np.r_[np.ones(nf, np.int8), np.zeros(len(state.points) - nf, np.int8)],
    }
    picks = {}
    for w in (0.0, 1.0):
        pol = make_policy("cost", weight=w, seed=0)
        pol.reset(env, seed=0)
        picks[w] = pol.act(obs)
    col = state.cells[:, 1]
    assert col[picks[1.0]] < 30 < col[picks[0.0]]
    assert state.points[picks[1.0], 3] < state.points[picks[0.0], 3]


def test_information_gain_counts_unknown_and_stops_at_walls():
    b = np.full((21, 21), UNKNOWN, dtype=np.uint8)
    b[10, 10] = FREE
    ig_open = information_gain(b, np.array([[10, 10]]), 5, n_rays=360)[0]
    b2 = b.copy()
    b2[8:13, 8:13] = OCCUPIED
    b2[10, 10] = FREE
    b2[9:12, 9:12] = FREE
    ig_boxed = information_gain(b2, np.array([[10, 10]]), 5, n_rays=360)[0]
    assert ig_boxed == 0
    assert 75 <= ig_open <= 105  # cells a radius-5 disc touches: between pi*4.5^2 and pi*5.7^2


@pytest.mark.parametrize("name", ["random", "greedy", "cost"])
def test_policies_finish_a_small_generated_map(name):
    from frontier4d.maps import generate_floorplan

    occ = generate_floorplan(3, size="small")
    env = ExploreEnv(maps=[occ], config=EnvConfig(max_points=8192, max_decisions=300))
    pol = make_policy(name, seed=0) if name != "greedy" else make_policy(name)
    obs, info = env.reset(seed=2)
    pol.reset(env, seed=0)
    term = trunc = info["explored_ratio"] >= 0.95
    while not (term or trunc):
        obs, _, term, trunc, info = env.step(pol.act(obs))
    assert info["explored_ratio"] >= 0.95, (name, info["explored_ratio"], info["decisions"])
    assert info["path_at_goal_m"] is not None
