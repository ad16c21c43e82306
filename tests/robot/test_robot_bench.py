"""``frontier4d bench robot``: its map is mid-exploration and its cases measure real decisions."""

from __future__ import annotations

import json

import numpy as np
import pytest

from frontier4d.bench import robot as bench
from frontier4d.robot import Explorer, ExplorerConfig


def test_bench_map_is_mid_exploration():
    grid, origin, poses = bench.make_map(seed=1, side_cells=240, known_m=6.0)
    assert grid.shape == (300, 300) and grid.dtype == np.int8
    known = grid >= 0
    assert 0.05 < known.mean() < 0.9 and set(np.unique(grid)) == {-1, 0, 100}
    assert set(poses) == {"at_frontier", "at_start"}
    ex = Explorer(ExplorerConfig(policy="greedy"))
    for pose in poses.values():
        ex.reset()
        r = ex.update(grid, 0.05, origin, pose)
        assert r.reason == "frontier" and r.n_frontier_cells > 10
        stages = ex.stage_times(grid, 0.05, origin, pose)
        assert set(stages) == {"read_and_resample", "state", "policy", "goal_and_path"}
        assert all(v >= 0 for v in stages.values())


@pytest.mark.slow
def test_bench_robot_json(capsys):
    from frontier4d.cli import main

    assert main(["bench", "robot", "--json", "--quick"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert {(c["policy"], c["pose"]) for c in d["cases"]} >= {
        ("stour", "at_frontier"),
        ("dgcnn", "at_frontier"),
    }
    for c in d["cases"]:
        cells = 1_440_000 if c["pose"] == "real_basement" else 4_000_000
        assert c["map_cells"] == cells and c["ms"] > 0 and c["cpu_ms"] > 0 and c["reason"] == "frontier"


def test_bench_real_map(data_dir):
    grid, origin, poses = bench.real_map()
    assert grid.shape == (1200, 1200) and list(poses) == ["real_basement"]
    r = Explorer(ExplorerConfig(policy="greedy")).update(grid, 0.05, origin, poses["real_basement"])
    assert r.reason == "frontier"
