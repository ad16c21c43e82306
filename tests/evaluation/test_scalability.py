"""Scalability study tooling: size parsing, one CSV row per (policy, size), resume, figure, CLI."""

from __future__ import annotations

import pytest

from frontier4d.errors import ConfigError
from frontier4d.evaluation.scalability import (
    COLUMNS,
    SCALABILITY_CSV,
    SCALABILITY_PNG,
    parse_sizes,
    read_scalability,
    scalability_study,
)


def test_parse_sizes():
    assert parse_sizes("512, 256,256") == [256, 512]
    assert parse_sizes([64]) == [64]
    for bad in ("", "abc", "16", "256,x"):
        with pytest.raises(ConfigError):
            parse_sizes(bad)


def test_study_rows_resume_and_figure(tmp_path):
    out = scalability_study("64,96", "greedy", tmp_path, episodes=1, decisions=2, seed=1)
    rows = read_scalability(out / SCALABILITY_CSV)
    assert [int(r["size"]) for r in rows] == [64, 96]
    assert tuple(rows[0]) == COLUMNS
    for r in rows:
        assert int(r["height"]) == int(r["width"]) == int(r["size"])
        assert int(r["cells"]) == int(r["size"]) ** 2
        assert 1 <= int(r["decisions"]) <= 2
        assert float(r["decision_ms_median"]) >= float(r["state_ms_median"]) > 0
        assert float(r["tracemalloc_peak_mib"]) > 0  # build_state allocates numpy arrays
        assert float(r["rss_growth_mib"]) >= 0 and int(r["n_points_max"]) > 0
    assert (out / SCALABILITY_PNG).stat().st_size > 0
    before = (out / SCALABILITY_CSV).read_text()
    scalability_study("64", "greedy", tmp_path, episodes=1, decisions=2, seed=1, figure=False)
    assert (out / SCALABILITY_CSV).read_text() == before  # (greedy, 64) already measured: skipped
    with open(out / SCALABILITY_CSV, "a") as f:
        f.write("greedy,128,12")  # a row cut off by a crash
    assert [int(r["size"]) for r in read_scalability(out / SCALABILITY_CSV)] == [64, 96]
    scalability_study("64", "greedy", tmp_path, episodes=1, decisions=2, seed=1, figure=False)
    assert (out / SCALABILITY_CSV).read_text() == before  # the torn line is cut, not appended to


def test_bad_arguments(tmp_path):
    with pytest.raises(ConfigError, match="unknown policy"):
        scalability_study("64", "nope", tmp_path)
    with pytest.raises(ConfigError, match="decisions"):
        scalability_study("64", "greedy", tmp_path, decisions=0)


def test_cli(tmp_path):
    from frontier4d.cli import main

    assert (
        main(
            [
                "scalability",
                "--sizes",
                "64",
                "--policy",
                "greedy",
                "--out",
                str(tmp_path),
                "--episodes",
                "1",
                "--decisions",
                "1",
            ]
        )
        == 0
    )
    assert len(read_scalability(tmp_path / SCALABILITY_CSV)) == 1
    assert main(["scalability", "--sizes", "8", "--out", str(tmp_path)]) == 1
