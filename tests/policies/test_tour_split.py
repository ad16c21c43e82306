"""Frontier groups cut into pieces (``TourConfig.split_m``): the cut itself, the stops it gives the tour,
the ``stour`` policy, and the configs it refuses."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st_

from frontier4d.env import ExploreEnv
from frontier4d.errors import ConfigError
from frontier4d.planning.deadends import dead_end_groups
from frontier4d.planning.tours import (
    TourConfig,
    choose_tour_row,
    row_costs,
    split_group_rows,
    tour_cost_rows,
    tour_costs_and_choice,
    tour_first_costs,
    tour_stops,
)
from frontier4d.policies import make_policy
from frontier4d.policies.tour import CTOUR_CONFIG, STOUR_CONFIG


def _span(cells: np.ndarray) -> float:
    """Extent of ``cells`` along their first principal axis."""
    c = cells - cells.mean(axis=0)
    axis = np.linalg.svd(c, full_matrices=False)[2][0]
    p = c @ axis
    return float(p.max() - p.min())


@settings(max_examples=60, deadline=None)
@given(
    st_.lists(st_.tuples(st_.integers(0, 60), st_.integers(0, 60)), min_size=1, max_size=80, unique=True),
    st_.floats(2.0, 40.0),
)
def test_pieces_partition_the_group_and_are_short(cells, max_cells) -> None:
    cells = np.array(cells, dtype=np.int64)
    rows = np.arange(100, 100 + len(cells))
    pieces = split_group_rows(rows, cells, max_cells)
    got = np.sort(np.concatenate(pieces))
    np.testing.assert_array_equal(got, rows)  # every row in exactly one piece
    for p in pieces:
        assert len(p) > 0 and np.all(np.diff(p) > 0)  # rows keep their order
        c = cells[p - 100].astype(np.float64)
        if len(p) > 1 and _span(c) > max_cells + 1e-9:
            # only a piece whose cells all project onto its median cannot be cut further
            ax = np.linalg.svd(c - c.mean(0), full_matrices=False)[2][0]
            proj = (c - c.mean(0)) @ ax
            assert np.allclose(proj, np.median(proj))
    # the pieces and their order do not depend on the sign of the axis the linear algebra returns
    svd = np.linalg.svd

    def flipped(a, full_matrices=True):
        u, s, vt = svd(a, full_matrices=full_matrices)
        return -u, s, -vt

    np.linalg.svd = flipped
    try:
        again = split_group_rows(rows, cells, max_cells)
    finally:
        np.linalg.svd = svd
    assert [list(p) for p in again] == [list(p) for p in pieces]


def test_cells_tied_at_the_top_are_cut_from_the_rest() -> None:
    # more than half the cells share the highest projection, so "at or below the median" is every
    # cell; the cut then goes below the tied cells (hypothesis found this case; it was left whole)
    cells = np.array([[46, 45], [8, 54], [47, 56]])
    pieces = split_group_rows(np.arange(3), cells, 2.0)
    assert sorted(len(p) for p in pieces) == [1, 1, 1]
    every = split_group_rows(np.arange(5), np.array([[0, 5], [46, 45], [8, 54], [47, 56], [60, 0]]), 2.0)
    assert sorted(len(p) for p in every) == [1] * 5


def test_a_straight_frontier_is_cut_into_even_pieces() -> None:
    cells = np.stack([np.full(64, 10), np.arange(64)], axis=1)  # 64 cells in a row: 4 m at 16 px/m
    pieces = split_group_rows(np.arange(64), cells, 32.0)  # 2 m pieces
    assert [len(p) for p in pieces] == [32, 32]
    assert list(pieces[0]) == list(range(32))
    assert len(split_group_rows(np.arange(64), cells, 10.0)) == 8
    assert len(split_group_rows(np.arange(64), cells, 100.0)) == 1


@pytest.fixture(scope="module")
def deep_env(dtour_env):
    return dtour_env("generated:5", 4, 22)


def test_stops_are_the_pieces_of_the_kept_groups(deep_env) -> None:
    env, _ = deep_env
    u = env.unwrapped
    st = u.state
    closed = dead_end_groups(u.sim.belief, st, CTOUR_CONFIG)
    goal = u.last_goal_rc
    whole = tour_stops(st, dataclasses.replace(CTOUR_CONFIG, k=14), closed=closed, prev_goal=goal)
    cut = tour_stops(st, dataclasses.replace(STOUR_CONFIG, k=14), closed=closed, prev_goal=goal)
    group = st.frontier_group_of_point[: st.n_frontier]
    # the same groups, each now at least once, and the long ones more than once
    assert set(group[cut]) == set(group[whole])
    assert len(cut) > len(whole)
    counts = np.bincount(group[cut], minlength=int(st.n_frontier_groups))
    for g in set(group[whole]):
        span_m = _span(st.cells[: st.n_frontier][group == g].astype(np.float64)) * st.resolution_m
        assert counts[g] >= 1 and (counts[g] > 1) == (span_m > STOUR_CONFIG.split_m)
    cost = row_costs(st, STOUR_CONFIG, goal)
    assert np.all(np.diff(cost[cut]) >= 0)  # cheapest first


def test_split_zero_is_ctour_and_stour_reaches_the_goal_reproducibly() -> None:
    def run(policy, seed=3, n=400):
        env = ExploreEnv(maps=["generated:2:small"])
        obs, info = env.reset(seed=seed)
        policy.reset(env)
        acts = []
        for _ in range(n):
            a = policy.act(obs)
            acts.append(a)
            obs, _, term, trunc, info = env.step(a)
            if term or trunc:
                break
        return acts, info

    ctour_acts, _ = run(make_policy("ctour"))
    zero_acts, _ = run(make_policy("stour", split_m=0.0))
    assert zero_acts == ctour_acts
    a1, info = run(make_policy("stour"))
    a2, _ = run(make_policy("stour"))
    assert a1 == a2 and info["explored_ratio"] >= 0.95


def test_stour_chooses_a_stop_and_refuses_bad_configs(deep_env) -> None:
    env, obs = deep_env
    u = env.unwrapped
    closed = dead_end_groups(u.sim.belief, u.state, STOUR_CONFIG)
    row = choose_tour_row(u.state, STOUR_CONFIG, closed=closed, prev_goal=u.last_goal_rc)
    assert row in set(tour_stops(u.state, STOUR_CONFIG, closed=closed, prev_goal=u.last_goal_rc))
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ConfigError, match="split_m"):
            TourConfig(split_m=bad).validate()
        with pytest.raises(ConfigError, match="split_m"):
            make_policy("stour", split_m=bad)


def test_the_split_tour_channel_has_one_value_per_piece(deep_env) -> None:
    env, _ = deep_env
    u = env.unwrapped
    st = u.state
    closed = dead_end_groups(u.sim.belief, st, STOUR_CONFIG)
    nosplit = dataclasses.replace(STOUR_CONFIG, commit_m=0.0)
    rows = tour_cost_rows(st, nosplit, closed=closed)
    reps, firsts = tour_first_costs(st, nosplit, closed=closed)
    # every row reads the tour that visits its piece first: the piece's stop value, within each piece
    nf = int(st.n_frontier)
    group = st.frontier_group_of_point[:nf]
    finite = np.isfinite(rows)
    assert set(group[finite]) == set(group[reps])
    np.testing.assert_allclose(rows[reps], firsts - firsts.min(), rtol=0, atol=1e-4)
    assert rows[reps[np.argmin(firsts)]] == 0.0
    values_per_group = {g: set(np.round(rows[(group == g) & finite], 4)) for g in set(group[reps])}
    assert any(len(v) > 1 for v in values_per_group.values())  # a long group: several pieces
    for i in np.flatnonzero(finite):  # a row reads the value of a stop of its own group
        assert group[i] in set(group[reps[np.isclose(firsts - firsts.min(), rows[i], atol=1e-4)]])
    # the committed split channel adds each row's own cost over its piece's stop; the choice row reads 0
    goal = u.last_goal_rc
    rows_c, choice = tour_costs_and_choice(st, STOUR_CONFIG, closed, goal)
    assert rows_c[choice] == 0.0
    assert choice == choose_tour_row(st, STOUR_CONFIG, closed=closed, prev_goal=goal)


def test_the_stour_net_config_reads_the_stour_channel(tmp_path) -> None:
    from frontier4d.learning.dagger import ImitateConfig
    from frontier4d.learning.imitate import _start_net
    from frontier4d.nets import FrontierQNet, get_net_config
    from frontier4d.nets.weights import save_policy_weights
    from frontier4d.policies.dgcnn import channel_tour_config

    assert channel_tour_config(get_net_config("tour-pieces")) is STOUR_CONFIG
    assert channel_tour_config(get_net_config("tour-committed")) is CTOUR_CONFIG
    with pytest.raises(ConfigError, match="tour_split_m"):
        ImitateConfig(tour_split_m=float("nan")).validate()
    # DAgger marks a net with the split channel, and refuses one without a tour channel
    path = tmp_path / "w.safetensors"
    save_policy_weights(FrontierQNet(get_net_config("tour-committed")), path)
    net = _start_net(path, ImitateConfig(tour_feature=True, tour_commit_m=1.0, tour_split_m=2.0))
    assert net.config == get_net_config("tour-pieces")
    with pytest.raises(ConfigError, match="no tour of a tour channel commits 0.5 m and splits at 2.0 m"):
        _start_net(path, ImitateConfig(tour_feature=True, tour_commit_m=0.5, tour_split_m=2.0))
    save_policy_weights(FrontierQNet(get_net_config("default")), path)
    with pytest.raises(ConfigError, match="tour_split_m needs the tour channel"):
        _start_net(path, ImitateConfig(tour_split_m=2.0))
