"""The full-knowledge oracle tour: exact corridor answers, coverage re-checked with the numpy laser,
visibility sets against the reference scan, TSP heuristics against brute force, the batch CSV on the
evaluation's starts, the ratio table."""

from __future__ import annotations

import csv
import dataclasses
import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from frontier4d.config import EnvConfig, SimConfig
from frontier4d.errors import ConfigError, PoseError
from frontier4d.evaluation.oracle import ORACLE_COLUMNS, ORACLE_CSV, ratio_table, read_oracle, run_oracle
from frontier4d.evaluation.records import COLUMNS, EvaluationError
from frontier4d.grid import FREE, UNKNOWN
from frontier4d.maps import OccupancyMap, generate_floorplan
from frontier4d.planning.coverage import (
    _build_problem,
    greedy_set_cover,
    nearest_neighbour_path,
    open_tsp,
    oracle_tour,
    prune_redundant,
    visibility_sets,
)
from frontier4d.sim import Simulator
from frontier4d.sim.sim_reference import scan_numpy

RES = 1.0 / 16


def corridor(length: int = 160) -> OccupancyMap:
    """7 free rows x ``length`` free columns inside a one-cell wall."""
    g = np.ones((9, length + 2), np.uint8)
    g[1:8, 1 : length + 1] = 0
    return OccupancyMap(grid=g, resolution_m=RES, name=f"corridor{length}")


START = ((3 + 0.5) * RES, (4 + 0.5) * RES, 0.0)  # map cell (row 4, col 3): the corridor's left end


def test_corridor_full_coverage_is_exact():
    # The far end (column 160, cells up to x = 161 in cell units) must be entered by a beam at t < 32
    # cells: the last viewpoint needs 160 - (c + 0.5) < sqrt(32^2 - 2.5^2) (corner rows are 2.5 cells
    # off the viewpoint row), i.e. c >= 129. Viewpoints sit on the padded lattice (every 4 cells, map
    # columns 3, 7, ...), so the last one is column 131 on map row 3 (the only lattice row in C-space);
    # the start is on row 4: one diagonal step, then 127 straight ones.
    tour = oracle_tour(corridor(), START, coverage=1.0)
    assert tour.reached and tour.coverage == 1.0
    expected_cells = 127 + math.sqrt(2.0)
    assert tour.length_m == pytest.approx(expected_cells * RES, abs=1e-9)
    xs = tour.tour_xy[:, 0] / RES
    assert xs[-1] == pytest.approx(131.5)
    assert np.all(np.diff(xs) > 0)  # a corridor is toured in one direction


def test_corridor_95_percent_within_one_lattice_step():
    # 95% of 7 x 160 cells = 1064: the last 8 columns may stay unseen, so the tour must see column 152:
    # 153 - (c + 0.5) < ~31.9 -> last viewpoint on lattice column 123 at the earliest (120 + sqrt 2 cells).
    # Greedy set cover is a heuristic: allow one lattice step more, never less.
    tour = oracle_tour(corridor(), START, coverage=0.95)
    best = (119 + math.sqrt(2.0)) * RES
    assert tour.reached and tour.coverage >= 0.95
    assert best - 1e-9 <= tour.length_m <= best + 0.25 + 1e-9
    assert tour.length_m <= min(tour.lengths_m.values()) + 1e-12
    assert set(tour.lengths_m) == {"setcover", "costaware"}


def test_start_scan_alone_can_be_enough():
    tour = oracle_tour(corridor(40), START, coverage=0.5)
    assert tour.start_coverage >= 0.5
    assert tour.length_m == 0.0 and len(tour.order) == 0 and tour.reached


def _replay_coverage(occ_map: OccupancyMap, start_pose, tour_xy: np.ndarray, cfg: SimConfig) -> float:
    """Explored ratio after the noise-free start rotation scan and a 360-degree numpy-reference scan at
    every tour viewpoint (independent of the oracle's numba visibility kernel)."""
    cfg = dataclasses.replace(cfg, laser_noise_sigma_m=0.0)
    sim = Simulator(occ_map, cfg, np.random.default_rng(0), backend="numpy")
    sim.reset(start_pose=start_pose)
    belief = sim.belief.copy()
    n = int(round(360.0 / cfg.laser_resolution_deg))
    ang = np.deg2rad(np.arange(n) * (360.0 / n))
    for x, y in tour_xy:
        sx, sy = sim.map_to_sim(float(x), float(y))
        scan_numpy(
            sim.gt,
            belief,
            sim.reachable_free,
            sx / RES,
            sy / RES,
            np.cos(ang),
            np.sin(ang),
            np.zeros(n),
            cfg.laser_range_m / RES,
            np.zeros(n),
            np.zeros(n, dtype=bool),
        )
    return float(((belief == FREE) & sim.reachable_free).sum() / sim.reachable_free.sum())


@pytest.fixture(scope="module")
def small_map() -> OccupancyMap:
    return generate_floorplan(3, "small")


@pytest.fixture(scope="module")
def small_start(small_map):
    from frontier4d.env import sample_start_pose

    return sample_start_pose(small_map, SimConfig(), np.random.default_rng(1))


def test_coverage_holds_on_replay_and_same_inputs_same_tour(small_map, small_start):
    a = oracle_tour(small_map, small_start)
    b = oracle_tour(small_map, small_start)
    assert a.reached and a.coverage >= 0.95
    assert _replay_coverage(small_map, small_start, a.tour_xy, SimConfig()) == pytest.approx(a.coverage)
    assert a.length_m == b.length_m and a.method == b.method
    np.testing.assert_array_equal(a.viewpoints_xy, b.viewpoints_xy)
    np.testing.assert_array_equal(a.order, b.order)
    assert sorted(a.order.tolist()) == list(range(len(a.viewpoints_xy)))


def test_oracle_not_longer_than_greedy_from_the_same_start(small_map, small_start):
    from frontier4d.env import ExploreEnv
    from frontier4d.policies import make_policy

    env = ExploreEnv(config=EnvConfig())
    policy = make_policy("greedy")
    obs, info = env.reset(seed=0, options={"map": small_map, "start_pose": small_start})
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        done = terminated or truncated
    assert info["path_at_goal_m"] is not None
    tour = oracle_tour(small_map, small_start)
    assert 0 < tour.length_m <= info["path_at_goal_m"]


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n_view=st.integers(1, 6))
def test_visibility_sets_match_the_numpy_reference_scan(seed, n_view):
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(8, 40)), int(rng.integers(8, 40))
    grid = (rng.random((h, w)) < 0.25).astype(np.uint8)
    grid[[0, -1], :] = 1
    grid[:, [0, -1]] = 1
    free = np.argwhere(grid == 0)
    if len(free) == 0:
        return
    cfg = SimConfig(
        laser_range_m=float(rng.uniform(0.3, 2.0)), laser_resolution_deg=float(rng.choice([1, 5]))
    )
    reach = grid == 0  # any mask works: count every free cell
    ids = np.full(grid.shape, -1, np.int32)
    ids[reach] = np.arange(int(reach.sum()), dtype=np.int32)
    cells = free[rng.integers(len(free), size=n_view)]
    indptr, flat = visibility_sets(grid, ids, cells, cfg, int(reach.sum()))
    n = int(round(360.0 / cfg.laser_resolution_deg))
    ang = np.deg2rad(np.arange(n) * (360.0 / n))
    for v, (r, c) in enumerate(cells):
        belief = np.full(grid.shape, UNKNOWN, np.uint8)
        scan_numpy(
            grid,
            belief,
            reach,
            c + 0.5,
            r + 0.5,
            np.cos(ang),
            np.sin(ang),
            np.zeros(n),
            cfg.laser_range_m / RES,
            np.zeros(n),
            np.zeros(n, dtype=bool),
        )
        expected = np.sort(ids[(belief == FREE) & reach])
        np.testing.assert_array_equal(np.sort(flat[indptr[v] : indptr[v + 1]]), expected)


def _brute_open_path(d: np.ndarray) -> float:
    n = d.shape[0]
    return min(
        sum(d[a, b] for a, b in itertools.pairwise((0, *p))) for p in itertools.permutations(range(1, n))
    )


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 7))
def test_open_tsp_is_a_valid_improvement_of_nearest_neighbour(seed, n):
    pts = np.random.default_rng(seed).random((n, 2))
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    order, length = open_tsp(d)
    assert order[0] == 0 and sorted(order.tolist()) == list(range(n))
    assert length == pytest.approx(sum(d[a, b] for a, b in itertools.pairwise(order)))
    nn = nearest_neighbour_path(d)
    assert length <= sum(d[a, b] for a, b in itertools.pairwise(nn)) + 1e-9
    assert length >= _brute_open_path(d) - 1e-9


def test_open_tsp_on_a_line_is_optimal():
    x = np.array([0.0, 5.0, -1.0, 2.0, 9.0, -3.0])  # start in the middle: go to the near end first
    d = np.abs(x[:, None] - x[None])
    _, length = open_tsp(d)
    assert length == pytest.approx(3.0 + 12.0)  # 0 -> -3 (3), then -3 -> 9 (12)


def test_greedy_set_cover_and_pruning_on_a_hand_made_instance():
    # universe 0..5; sets: A={0,1,2,3}, B={0,1}, C={2,3}, D={4,5}, E={3,4}
    sets = [[0, 1, 2, 3], [0, 1], [2, 3], [4, 5], [3, 4]]
    indptr = np.cumsum([0] + [len(s) for s in sets]).astype(np.int64)
    ids = np.concatenate([np.array(s, np.int32) for s in sets])
    covered = np.zeros(6, dtype=bool)
    chosen = greedy_set_cover(indptr, ids, covered, 6)
    assert chosen.tolist() == [0, 3] and covered.all()
    base = np.zeros(6, dtype=bool)
    assert prune_redundant(indptr, ids, base, [1, 2, 0, 3], 6) == [1, 2, 3]  # the latest redundant goes
    covered = np.zeros(6, dtype=bool)
    assert greedy_set_cover(indptr, ids, covered, 5).tolist() == [0, 3]
    covered = np.ones(6, dtype=bool)
    assert greedy_set_cover(indptr, ids, covered, 6).tolist() == []


def test_candidates_are_reachable_cspace_lattice_cells(small_map, small_start):
    p = _build_problem(small_map, small_start, SimConfig(), 0.95, 0.25)
    r, c = p.cand_cells[:, 0], p.cand_cells[:, 1]
    assert np.all(r % 4 == 0) and np.all(c % 4 == 0)
    assert np.all(p.sim.cspace_free[r, c]) and np.all(np.isfinite(p.start_dist_c))
    assert p.target == math.ceil(0.95 * int(p.sim.reachable_free.sum()))


def test_bad_inputs_raise_one_clear_error():
    m = corridor(40)
    with pytest.raises(ConfigError, match="coverage"):
        oracle_tour(m, START, coverage=0.0)
    with pytest.raises(ConfigError, match="spacing_m"):
        oracle_tour(m, START, spacing_m=-1)
    with pytest.raises(ConfigError, match="method"):
        oracle_tour(m, START, methods=["tsp"])
    with pytest.raises(PoseError):
        oracle_tour(m, (0.5 * RES, 0.5 * RES, 0.0))  # inside the wall


def test_run_oracle_uses_the_evaluation_starts_and_resumes(tmp_path, small_map):
    from frontier4d.evaluation.jobs import Backend, build_jobs, load_maps

    out = run_oracle([small_map], trials=2, seed=5, out_dir=tmp_path / "o", progress=False)
    rows = read_oracle(out / ORACLE_CSV)
    assert [(r["map"], int(r["trial"])) for r in rows] == [(small_map.name, 0), (small_map.name, 1)]
    entries = load_maps([small_map], EnvConfig(), Backend())
    jobs = build_jobs(entries, ["greedy"], 2, 5, EnvConfig(), Backend())
    for r, j in zip(rows, jobs, strict=True):
        assert (float(r["start_x_m"]), float(r["start_y_m"]), float(r["start_theta_rad"])) == j.start_pose
        assert r["success"] == "1" and float(r["coverage"]) >= 0.95
    before = (out / ORACLE_CSV).read_bytes()
    run_oracle([small_map], trials=2, seed=5, out_dir=out, progress=False)
    assert (out / ORACLE_CSV).read_bytes() == before
    with pytest.raises(EvaluationError, match="spacing_m"):
        run_oracle([small_map], trials=2, seed=5, out_dir=out, spacing_m=0.5, progress=False)
    with pytest.raises(
        EvaluationError, match="other settings \\(seed: 5 then, 6 now; spacing_m: .* then, 0.5 now"
    ):
        run_oracle([small_map], trials=2, seed=6, out_dir=out, spacing_m=0.5, progress=False)


def _write_csv(path, columns, rows):
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(columns)
        for r in rows:
            w.writerow([r.get(c, "") for c in columns])


def test_ratio_table_exact_values(tmp_path):
    ev, orc = tmp_path / "e", tmp_path / "o"
    ev.mkdir()
    orc.mkdir()
    eps = []
    for trial, (g, c) in enumerate([(20.0, 30.0), (30.0, None), (15.0, 20.0)]):
        for pol, path in (("greedy", g), ("cost", c)):
            eps.append(
                {
                    "map": "m",
                    "policy": pol,
                    "trial": trial,
                    "seed": 0,
                    "start_x_m": 1.0 + trial,
                    "start_y_m": 2.0,
                    "start_theta_rad": 0.0,
                    "success": "0" if path is None else "1",
                    "path_length_m": "" if path is None else path,
                }
            )
    _write_csv(ev / "episodes.csv", COLUMNS, eps)
    orows = [
        {"map": "m", "trial": t, "start_x_m": 1.0 + t, "start_y_m": 2.0, "success": "1", "length_m": 10.0}
        for t in range(3)
    ]
    _write_csv(orc / ORACLE_CSV, ORACLE_COLUMNS, orows)
    rows = {(r.map, r.policy): r for r in ratio_table(ev, orc, figure=False)}
    g = rows[("m", "greedy")]
    assert g.n == 3 and g.mean == pytest.approx(65 / 30) and g.median == pytest.approx(2.0)
    assert g.p10 == pytest.approx(np.percentile([2.0, 3.0, 1.5], 10)) and g.max == pytest.approx(3.0)
    c = rows[("m", "cost")]
    assert c.n == 2 and c.mean == pytest.approx(2.5)
    assert rows[("ALL", "cost")].n == 2
    assert (orc / "oracle_ratio.md").read_text().startswith("| map | policy |")
    orows[1]["start_x_m"] = 9.0
    _write_csv(orc / ORACLE_CSV, ORACLE_COLUMNS, orows)
    with pytest.raises(EvaluationError, match="same --seed"):
        ratio_table(ev, orc, figure=False)
    for r in orows:  # an oracle of another map: no start in common is an error, not an empty table
        r["map"] = "other"
    _write_csv(orc / ORACLE_CSV, ORACLE_COLUMNS, orows)
    with pytest.raises(EvaluationError, match="share no start .* evaluation ran on m, the oracle on other"):
        ratio_table(ev, orc, figure=False)


def test_cli_oracle_then_ratio(tmp_path, capsys):
    from frontier4d.cli import main

    g = np.ones((12, 60), np.uint8)
    g[1:11, 1:59] = 0
    np.save(tmp_path / "box.npy", g)
    out = tmp_path / "o"
    assert (
        main(
            [
                "oracle",
                "--maps",
                str(tmp_path / "box.npy"),
                "--trials",
                "2",
                "--seed",
                "1",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    rows = read_oracle(out / ORACLE_CSV)
    assert len(rows) == 2 and all(r["success"] == "1" for r in rows)
    assert (
        main(
            [
                "oracle",
                "--maps",
                str(tmp_path / "box.npy"),
                "--trials",
                "1",
                "--seed",
                "1",
                "--out",
                str(out),
                "--coverage",
                "2",
            ]
        )
        == 1
    )
    assert "coverage" in capsys.readouterr().err


def test_ratio_means_do_not_depend_on_row_order(tmp_path):
    """Episodes finish in a different order with more workers or after a resume: the table is the same."""
    rng = np.random.default_rng(1)
    paths = rng.uniform(10.0, 90.0, size=40) * (1 + 1e-9 * rng.standard_normal(40))
    eps = [
        {
            "map": "m",
            "policy": "greedy",
            "trial": t,
            "seed": 0,
            "start_x_m": 1.0 + t,
            "start_y_m": 2.0,
            "start_theta_rad": 0.0,
            "success": "1",
            "path_length_m": repr(float(p)),
        }
        for t, p in enumerate(paths)
    ]
    orc = tmp_path / "o"
    orc.mkdir()
    orows = [
        {"map": "m", "trial": t, "start_x_m": 1.0 + t, "start_y_m": 2.0, "success": "1", "length_m": 3.0 + t}
        for t in range(40)
    ]
    _write_csv(orc / ORACLE_CSV, ORACLE_COLUMNS, orows)
    means = set()
    for k in range(6):
        ev = tmp_path / f"e{k}"
        ev.mkdir()
        _write_csv(ev / "episodes.csv", COLUMNS, [eps[i] for i in rng.permutation(40)] if k else eps)
        means |= {(r.map, r.mean) for r in ratio_table(ev, orc, out_dir=tmp_path / f"r{k}", figure=False)}
    assert len(means) == 2  # one mean for m, one for ALL, bit for bit
