"""The team oracle: the tour split is exact among contiguous splits, and more robots never need longer."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from frontier4d.config import SimConfig
from frontier4d.team import team_start_poses
from frontier4d.team.oracle import split_open_tour, team_oracle


@pytest.mark.parametrize("seed", range(6))
def test_split_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    k, n = 3, 6
    pts, st = rng.uniform(0, 10, (n, 2)), rng.uniform(0, 10, (k, 2))
    dt = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
    ds = np.hypot(*(st[:, None] - pts[None]).transpose(2, 0, 1))
    best, runs = split_open_tour(ds, dt)
    brute = np.inf
    for order in itertools.permutations(range(k)):
        for cuts in itertools.combinations_with_replacement(range(n + 1), k - 1):
            b = (0, *cuts, n)
            worst = 0.0
            for s in range(k):
                i, j = b[s], b[s + 1]
                if j > i:
                    run = sum(dt[t, t + 1] for t in range(i, j - 1))
                    worst = max(worst, min(ds[order[s], i], ds[order[s], j - 1]) + run)
            brute = min(brute, worst)
    assert best == pytest.approx(brute)
    assert sorted(r for r, _, _ in runs) == list(range(k))
    assert [i for _, i, _ in runs][0] == 0 and runs[-1][2] == n


def test_more_robots_shorter_makespan(two_rooms):
    poses = team_start_poses(two_rooms, SimConfig(), (1.0, 1.2, 0.3), 3, np.random.default_rng(0))
    got = [team_oracle(two_rooms, poses[:k]) for k in (1, 2, 3)]
    spans = [g["makespan_m"] for g in got]
    # a robot's reordered run is kept only when shorter: never longer than the split's own runs
    assert all(g["makespan_m"] <= g["split_m"] + 1e-9 for g in got)
    one = team_oracle(two_rooms, poses[:1])
    assert one["makespan_m"] <= one["single_m"] + 1e-9
    assert spans[0] >= spans[1] >= spans[2] > 0
