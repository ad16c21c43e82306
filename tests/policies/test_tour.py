"""The tour baseline: exact open-tour solver, valid and reproducible episodes, clear errors."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from frontier4d.errors import ConfigError
from frontier4d.planning.tours import (
    MAX_STOPS,
    TourConfig,
    choose_tour_row,
    open_tour_costs,
    open_tour_first,
    tour_first_costs,
    tour_stops,
)
from frontier4d.policies import available_policies, make_policy


def _brute_force(d0: np.ndarray, dd: np.ndarray) -> float:
    best = np.inf
    for perm in itertools.permutations(range(len(d0))):
        c = d0[perm[0]] + sum(dd[a, b] for a, b in itertools.pairwise(perm))
        best = min(best, c)
    return best


@pytest.mark.parametrize("k", [1, 2, 3, 5, 7])
def test_held_karp_matches_brute_force(k: int) -> None:
    rng = np.random.default_rng(k)
    for _ in range(5):
        pts = rng.uniform(-5, 5, size=(k + 1, 2))
        full = np.linalg.norm(pts[:, None] - pts[None], axis=2)
        d0, dd = full[0, 1:], full[1:, 1:]
        first, cost = open_tour_first(d0, dd)
        assert cost == pytest.approx(_brute_force(d0, dd))
        # the returned first stop starts a tour of that cost
        rest = [i for i in range(k) if i != first]
        best_rest = min(
            (
                d0[first] + sum(dd[a, b] for a, b in itertools.pairwise((first, *p)))
                for p in itertools.permutations(rest)
            ),
            default=d0[first],
        )
        assert best_rest == pytest.approx(cost)


def test_tour_can_skip_the_nearest_stop() -> None:
    # robot at 0 on a line, stops at +1 and +5 and at -1.5: greedy goes to +1 (then +5, then back to
    # -1.5: 11.5 m); the tour takes the short side first (-1.5, then +1, +5: 1.5 + 2.5 + 4 = 8 m)
    xs = np.array([1.0, 5.0, -1.5])
    first, cost = open_tour_first(np.abs(xs), np.abs(xs[:, None] - xs[None]))
    assert first == 2 and cost == pytest.approx(8.0)


def test_registered_and_config_errors() -> None:
    assert "tour" in available_policies()
    with pytest.raises(ConfigError, match="tour k must be in 1"):
        make_policy("tour", k=MAX_STOPS + 1)
    with pytest.raises(ConfigError, match="min_cells must be >= 0"):
        make_policy("tour", min_cells=-1)
    with pytest.raises(ConfigError, match="discount must be in"):
        make_policy("tour", discount=1.5)
    with pytest.raises(ConfigError, match="needs reset"):
        make_policy("tour").act({"points": np.zeros((2, 4)), "frontier_mask": np.array([1, 0])})


def _episode(env, pol, seed: int) -> tuple[float | None, list[int]]:
    obs, info = env.reset(seed=seed)
    pol.reset(env, seed=seed)
    actions = []
    for _ in range(200):
        a = pol.act(obs)
        assert 0 <= a < int(obs["frontier_mask"].sum())
        actions.append(a)
        obs, _, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            break
    return info["path_at_goal_m"], actions


def test_tour_explores_and_is_reproducible(small_env) -> None:
    pol = make_policy("tour")
    p1, a1 = _episode(small_env(), pol, seed=3)
    p2, a2 = _episode(small_env(), pol, seed=3)
    assert p1 is not None and p1 > 0
    assert (p1, a1) == (p2, a2)


def test_stops_are_one_per_group_nearest_first(small_env) -> None:
    env = small_env()
    env.reset(seed=0)
    st = env.unwrapped.state
    stops = tour_stops(st, TourConfig(k=MAX_STOPS, min_cells=0))
    groups = st.frontier_group_of_point[stops]
    assert len(set(groups.tolist())) == len(stops) == min(st.n_frontier_groups, MAX_STOPS)
    assert np.all(np.diff(st.points[stops, 3]) >= 0)
    for s, g in zip(stops, groups, strict=True):
        rows = np.flatnonzero(st.frontier_group_of_point[: st.n_frontier] == g)
        assert st.points[s, 3] == st.points[rows, 3].min()


def test_first_stop_costs_match_brute_force() -> None:
    rng = np.random.default_rng(7)
    for k in (1, 2, 4, 6):
        xy = rng.uniform(0, 10, (k, 2))
        d0 = np.linalg.norm(xy - [5.0, 5.0], axis=1)
        dd = np.linalg.norm(xy[:, None] - xy[None], axis=2)
        costs = open_tour_costs(d0, dd)
        for i in range(k):
            best = min(
                d0[i] + sum(dd[a, b] for a, b in itertools.pairwise((i, *rest)))
                for rest in itertools.permutations([j for j in range(k) if j != i])
            )
            assert costs[i] == pytest.approx(best)
        first, length = open_tour_first(d0, dd)
        assert costs.min() == pytest.approx(length) and costs[first] == pytest.approx(length)


def _state_with_stops(small_env, config: TourConfig, n: int = 3):
    """(a state of a short greedy walk with at least ``n`` tour stops under ``config``, its stops)."""
    env = small_env()
    env.reset(seed=0)
    for _ in range(40):  # walk greedily until the state has a few frontier groups
        st = env.unwrapped.state
        stops = tour_stops(st, config)
        if len(stops) >= n:
            return st, stops
        env.step(0)
    raise AssertionError(f"no state with {n} tour stops in 40 decisions")


def test_discount_spans_nearest_stop_to_full_tour(small_env) -> None:
    full = TourConfig(k=MAX_STOPS, min_cells=0)
    st, stops = _state_with_stops(small_env, full)
    # discount 0: the nearest kept stop; discount 1: the tour's first stop
    assert choose_tour_row(st, TourConfig(k=MAX_STOPS, min_cells=0, discount=0.0)) == stops[0]
    reps, costs = tour_first_costs(st, full)
    assert choose_tour_row(st, full) == reps[np.argmin(costs)]
    # in between: d0 + discount * tail, the tail being the full cost minus d0
    d0 = st.points[reps, 3]
    for lam in (0.25, 0.5, 0.75):
        cfg = TourConfig(k=MAX_STOPS, min_cells=0, discount=lam)
        reps_l, costs_l = tour_first_costs(st, cfg)
        assert np.array_equal(reps_l, reps)
        np.testing.assert_allclose(costs_l, d0 + lam * (costs - d0))
        assert choose_tour_row(st, cfg) == reps[np.argmin(costs_l)]


def _flood_count(hidden: np.ndarray, seeds: list[tuple[int, int]]) -> int:
    """Cells of ``hidden`` 4-connected to any seed (a plain BFS)."""
    seen = np.zeros_like(hidden)
    todo = [s for s in seeds if hidden[s]]
    for s in todo:
        seen[s] = True
    while todo:
        r, c = todo.pop()
        for nr, nc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            if (
                0 <= nr < hidden.shape[0]
                and 0 <= nc < hidden.shape[1]
                and hidden[nr, nc]
                and not seen[nr, nc]
            ):
                seen[nr, nc] = True
                todo.append((nr, nc))
    return int(seen.sum())


def test_hidden_areas_match_a_flood_fill_of_the_true_map(small_env) -> None:
    from frontier4d.grid import UNKNOWN
    from frontier4d.planning.tours import env_hidden_areas

    env = small_env()
    env.reset(seed=0)
    for _ in range(3):
        env.step(0)
    u = env.unwrapped
    st = u.state
    areas = env_hidden_areas(env)
    assert areas.shape == (st.n_frontier_groups,) and areas.dtype == np.int64
    hidden = (u.sim.belief == UNKNOWN) & u.sim.reachable_free
    for g in range(st.n_frontier_groups):
        seeds = [
            (int(r + dr), int(c + dc))
            for r, c in st.frontier_cells[st.frontier_groups == g]
            for dr in (-1, 0, 1)
            for dc in (-1, 0, 1)
        ]
        assert areas[g] == _flood_count(hidden, seeds)
    assert areas.max() > 0


def test_ptour_is_the_tour_without_its_privilege_and_needs_the_areas(small_env) -> None:
    assert "ptour" in available_policies()
    env = small_env()
    env.reset(seed=0)
    st = env.unwrapped.state
    with pytest.raises(ConfigError, match="privileged"):
        choose_tour_row(st, TourConfig(hidden_min_cells=1))
    with pytest.raises(ConfigError, match="hidden_min_cells must be >= 0"):
        make_policy("ptour", hidden_min_cells=-1)
    p_off = make_policy("ptour", hidden_min_cells=0)
    assert p_off.config == TourConfig()
    assert _episode(small_env(), p_off, seed=5) == _episode(small_env(), make_policy("tour"), seed=5)
    pol = make_policy("ptour")
    assert pol.config.privileged
    p1, a1 = _episode(small_env(), pol, seed=5)
    p2, a2 = _episode(small_env(), pol, seed=5)
    assert p1 is not None and (p1, a1) == (p2, a2)


def test_privileged_stops_drop_groups_hiding_too_little(small_env) -> None:
    st, stops = _state_with_stops(small_env, TourConfig(k=MAX_STOPS, min_cells=0))
    groups = st.frontier_group_of_point[stops]
    hidden = np.full(st.n_frontier_groups, 1000, dtype=np.int64)
    hidden[groups[0]] = 10  # the nearest group hides little: it is skipped
    priv = TourConfig(k=MAX_STOPS, min_cells=0, hidden_min_cells=100)
    assert np.array_equal(tour_stops(st, priv, hidden), stops[1:])
    hidden[:] = 0  # nothing hides enough: the rule is dropped, not the frontier
    assert np.array_equal(tour_stops(st, priv, hidden), stops)


def _corridor_state():
    """A known corridor between a closed 50-cell unknown pocket (west, walled off) and an unknown hall
    that reaches the map's border (east)."""
    from frontier4d.config import StateConfig
    from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
    from frontier4d.mapping import build_state

    b = np.full((60, 170), OCCUPIED, dtype=np.uint8)
    b[25:35, 10:120] = FREE
    b[25:35, 5:10] = UNKNOWN
    b[0:60, 120:170] = UNKNOWN
    return b, build_state(b, (30, 30), None, 1 / 16, StateConfig(), 0.15)


def _group_at(state, col_lo: int, col_hi: int) -> int:
    cols = state.frontier_cells[:, 1]
    (groups,) = [np.unique(state.frontier_groups[(cols >= col_lo) & (cols < col_hi)])]
    assert len(groups) == 1
    return int(groups[0])


def test_pocket_bounds_tell_a_closed_pocket_from_open_unknown_space() -> None:
    from frontier4d.planning.deadends import OPEN_POCKET, group_pocket_bounds

    b, st = _corridor_state()
    west, east = _group_at(st, 0, 60), _group_at(st, 60, 170)
    bounds = group_pocket_bounds(b, st)
    assert bounds.dtype == np.int64 and bounds.shape == (st.n_frontier_groups,)
    assert bounds[west] == 50 and bounds[east] == OPEN_POCKET
    # eroded by 2 cells, the 10 x 5 pocket keeps its 6 x 1 core (rows 27..32, col 7) and stays closed
    eroded = group_pocket_bounds(b, st, erode_cells=2)
    assert eroded[west] == 6 and eroded[east] == OPEN_POCKET
    # eroded by 3 cells nothing of the pocket is left: the west group can reveal nothing
    assert group_pocket_bounds(b, st, erode_cells=3)[west] == 0


def test_unknown_fractions_are_window_means_over_each_group() -> None:
    from frontier4d.grid import UNKNOWN
    from frontier4d.planning.deadends import group_unknown_fractions

    b, st = _corridor_state()
    r = 5
    frac = group_unknown_fractions(b, st, radius_cells=r)
    pad = np.pad(b == UNKNOWN, r)  # cells beyond the grid count as known
    for g in range(st.n_frontier_groups):
        cells = st.frontier_cells[st.frontier_groups == g]
        means = [pad[rr : rr + 2 * r + 1, cc : cc + 2 * r + 1].mean() for rr, cc in cells]
        assert frac[g] == pytest.approx(np.mean(means))
    west, east = _group_at(st, 0, 60), _group_at(st, 60, 170)
    assert frac[west] < frac[east]


def test_dead_end_rules_drop_the_closed_pocket_but_never_every_group() -> None:
    import dataclasses

    from frontier4d.planning.deadends import dead_end_groups, group_cell_counts, group_unknown_fractions

    b, st = _corridor_state()
    west = _group_at(st, 0, 60)
    cfg = TourConfig(k=MAX_STOPS, min_cells=0, pocket_min_cells=256)
    closed = dead_end_groups(b, st, cfg)
    assert closed.tolist() == [g == west for g in range(st.n_frontier_groups)]
    stops = tour_stops(st, cfg, closed=closed)
    assert west not in st.frontier_group_of_point[stops].tolist() and len(stops) >= 1
    every = np.ones(st.n_frontier_groups, dtype=bool)
    plain = tour_stops(st, TourConfig(k=MAX_STOPS, min_cells=0))
    assert np.array_equal(tour_stops(st, cfg, closed=every), plain)
    with pytest.raises(ConfigError, match="dead ends"):
        tour_stops(st, cfg)
    frac = group_unknown_fractions(b, st, radius_cells=16)
    between = float(frac.mean())  # the west group's fraction is below it, the east group's above
    sparse = TourConfig(k=MAX_STOPS, min_cells=0, sparse_max_cells=10_000, sparse_frac=between)
    assert dead_end_groups(b, st, sparse).tolist() == [g == west for g in range(st.n_frontier_groups)]
    small_only = dataclasses.replace(sparse, sparse_max_cells=int(group_cell_counts(st)[west]))
    assert not dead_end_groups(b, st, small_only).any()  # only groups of fewer cells are closed
    with pytest.raises(ConfigError, match="pocket_min_cells"):
        make_policy("tour", pocket_min_cells=-1)
    with pytest.raises(ConfigError, match="sparse_frac"):
        make_policy("tour", sparse_frac=1.5)


def test_dead_end_tour_explores_reproducibly(small_env) -> None:
    pol = make_policy("tour", discount=0.5, pocket_min_cells=256, pocket_erode_cells=2, sparse_max_cells=40)
    p1, a1 = _episode(small_env(), pol, seed=3)
    p2, a2 = _episode(small_env(), pol, seed=3)
    assert p1 is not None and (p1, a1) == (p2, a2)
