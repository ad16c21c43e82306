"""The harness with the real environment and the classic policies on a small generated map."""

from __future__ import annotations

import dataclasses

import pytest

from frontier4d.config import EnvConfig
from frontier4d.evaluation import evaluate, make_figures, read_episodes, summarize

SMALL = "generated:3:small"  # 6.25 m square floor plan (100 x 100 cells at 16 px/m)


def test_greedy_reaches_goal_and_is_reproducible(tmp_path):
    cfg = dataclasses.replace(EnvConfig(), max_decisions=100)
    a = evaluate([SMALL], ["greedy"], 1, 11, out_dir=tmp_path / "a", env_config=cfg, progress=False)
    b = evaluate([SMALL], ["greedy"], 1, 11, out_dir=tmp_path / "b", env_config=cfg, progress=False)
    ra = read_episodes(a / "episodes.csv")
    rb = read_episodes(b / "episodes.csv")
    assert len(ra) == 1 and ra[0]["success"] == "1", ra
    assert 0 < float(ra[0]["path_length_m"]) <= float(ra[0]["total_path_m"])
    assert [{k: v for k, v in r.items() if k != "wall_s"} for r in ra] == [
        {k: v for k, v in r.items() if k != "wall_s"} for r in rb
    ]


@pytest.mark.slow
def test_classic_policies_reach_goal_in_parallel(tmp_path):
    cfg = dataclasses.replace(EnvConfig(), max_decisions=200)
    out = evaluate(
        [SMALL, "generated:4:small"],
        ["random", "greedy", "cost"],
        2,
        5,
        workers=2,
        out_dir=tmp_path,
        env_config=cfg,
        progress=False,
    )
    rows = read_episodes(out / "episodes.csv")
    assert len(rows) == 12
    bad = [r for r in rows if r["success"] != "1"]
    assert not bad, bad
    s = summarize(out)
    assert all(x.success_rate == 1.0 and x.mean_path_m > 0 for x in s)
    names = {f.name for f in make_figures(out)}
    assert "path_length_boxplot.png" in names and len(names) == 5
