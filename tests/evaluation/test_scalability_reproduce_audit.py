"""Regressions of the scalability / reproduce audit: a resume with other settings is refused (naming the
setting), the smallest accepted size works, a failed run leaves no folder, episodes are capped, the help
shows the defaults, and reproduce checks its policies and override maps before writing or printing."""

from __future__ import annotations

import json

import pytest

from frontier4d.config import MAX_TRIALS
from frontier4d.errors import ConfigError, Frontier4DError
from frontier4d.evaluation.records import EvaluationError
from frontier4d.evaluation.reproduce import MapSets, Plan, reproduce
from frontier4d.evaluation.scalability import (
    MIN_SIZE,
    SCALABILITY_CSV,
    SCALABILITY_JSON,
    measure_size,
    parse_sizes,
    read_scalability,
    scalability_study,
)

SMALL = dict(episodes=1, decisions=2, seed=0, figure=False)


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("frontier4d: error: ")
    return err[0]


def test_resume_with_other_settings_is_refused_naming_the_setting(tmp_path, capsys):
    from frontier4d.cli import main

    out = tmp_path / "sc"
    scalability_study("64", "greedy", out, **SMALL)
    scalability_study("64", "random", out, **SMALL, policy_kwargs={"seed": 1})
    record = json.loads((out / SCALABILITY_JSON).read_text())
    assert (record["seed"], record["episodes"], record["decisions"]) == (0, 1, 2)
    assert record["policy_kwargs"] == {"greedy": {}, "random": {"seed": 1}}
    before = (out / SCALABILITY_CSV).read_text()
    for change, says in (
        (dict(seed=5), "seed=0, not 5"),
        (dict(episodes=2), "episodes=1, not 2"),
        (dict(decisions=3), "decisions=2, not 3"),
        (dict(max_points=4096), "max_points=32768, not 4096"),
    ):
        with pytest.raises(EvaluationError, match=says):
            scalability_study("64,96", "greedy", out, **{**SMALL, **change})
    with pytest.raises(EvaluationError, match="policy 'random' options"):
        scalability_study("64", "random", out, **SMALL, policy_kwargs={"seed": 2})
    scalability_study("64", "greedy", out, **SMALL)  # the same settings resume (nothing left to measure)
    assert (out / SCALABILITY_CSV).read_text() == before
    args = ["scalability", "--sizes", "64", "--episodes", "1", "--decisions", "2", "--out", str(out)]
    assert main([*args, "--seed", "5"]) == 1
    assert "seed=0, not 5" in _error_line(capsys)
    assert (out / SCALABILITY_CSV).read_text() == before

    # a folder from before the record: its rows' seed and episodes are checked, then it resumes
    (out / SCALABILITY_JSON).unlink()
    with pytest.raises(EvaluationError, match=f"seed=0 \\(its {SCALABILITY_CSV} rows\\), not 5"):
        scalability_study("64", "greedy", out, **{**SMALL, "seed": 5})
    with pytest.raises(EvaluationError, match="episodes=1 .*not 3"):
        scalability_study("64", "greedy", out, **{**SMALL, "episodes": 3})
    scalability_study("64", "greedy", out, **SMALL)
    assert (out / SCALABILITY_CSV).read_text() == before
    # a new size measured into it writes no record: one would claim this run's decisions for old rows
    scalability_study("64,72", "greedy", out, **SMALL)
    assert not (out / SCALABILITY_JSON).exists()
    assert {r["size"] for r in read_scalability(out / SCALABILITY_CSV)} == {"64", "72"}


def test_a_record_without_rows_binds_nothing(tmp_path):
    out = tmp_path / "sc"
    scalability_study("64", "greedy", out, **SMALL)
    (out / SCALABILITY_CSV).unlink()  # the rows gone, the record left
    scalability_study("64", "greedy", out, **{**SMALL, "decisions": 3})
    assert json.loads((out / SCALABILITY_JSON).read_text())["decisions"] == 3


def test_a_foreign_csv_says_to_use_another_folder(tmp_path):
    out = tmp_path / "sc"
    out.mkdir()
    (out / SCALABILITY_CSV).write_text("a,b\n1,2\n")
    with pytest.raises(EvaluationError, match="not a scalability file .*use another output folder"):
        scalability_study("64", "greedy", out, **SMALL)


def test_smallest_size_works_and_smaller_is_refused_without_a_folder(tmp_path, capsys):
    from frontier4d.cli import main

    for bad in ("32", "33", str(MIN_SIZE - 1), "100000"):
        with pytest.raises(ConfigError, match="map size"):
            parse_sizes(bad)
    assert parse_sizes(str(MIN_SIZE)) == [MIN_SIZE]
    for seed in (0, 1, 83, 309):  # seeds whose start scan explores a 49- or 50-cell plan completely
        assert measure_size(MIN_SIZE, "greedy", 1, 1, seed)["decisions"] == 1
    out = tmp_path / "sc32"
    for sizes in ("32", "33"):
        assert main(["scalability", "--sizes", sizes, "--episodes", "1", "--out", str(out)]) == 1
        assert "too small" in _error_line(capsys)
        assert not out.exists()


def test_a_run_failing_before_its_first_row_leaves_no_folder(tmp_path, monkeypatch):
    _no_measuring(monkeypatch)
    with pytest.raises(_Measured):
        scalability_study("64", "greedy", tmp_path / "a" / "b", **SMALL)
    assert not (tmp_path / "a").exists()
    (tmp_path / "given").mkdir()  # a folder that was there before is kept
    with pytest.raises(_Measured):
        scalability_study("64", "greedy", tmp_path / "given", **SMALL)
    assert (tmp_path / "given").is_dir()


class _Measured(Exception):
    """Raised by a stub measurement: the run got past its argument checks."""


def _no_measuring(monkeypatch) -> None:
    import frontier4d.evaluation.scalability as scal

    def measured(*args, **kwargs):
        raise _Measured

    monkeypatch.setattr(scal, "measure_size", measured)


def test_episodes_are_capped_and_help_shows_the_defaults(tmp_path, monkeypatch, capsys):
    from frontier4d.cli import main

    _no_measuring(monkeypatch)  # a check that is missing fails the test at once, not after hours

    with pytest.raises(ConfigError, match=f"at most {MAX_TRIALS}"):
        scalability_study("64", "greedy", tmp_path / "e", episodes=MAX_TRIALS + 1)
    assert main(["scalability", "--episodes", "100000000", "--out", str(tmp_path / "e")]) == 1
    assert "episodes must be at most" in _error_line(capsys)
    assert not (tmp_path / "e").exists()
    with pytest.raises(SystemExit):
        main(["scalability", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default 256,512,1024,2048)" in text and "seed (default 0)" in text


@pytest.mark.parametrize(
    "args, says",
    [
        (["--policies", ""], "no policy given"),
        (["--policies", ","], "no policy given"),
        (["--policies", "nosuch", "--maps-override", "generated:0:small"], "unknown policy 'nosuch'"),
        (["--policies", "greedy", "--maps-override", "/nonexist.json"], "/nonexist.json"),
        (["--policies", "greedy", "--maps-override", "BAD"], "invalid JSON"),
    ],
)
def test_reproduce_checks_its_arguments_before_writing_or_printing(tmp_path, monkeypatch, capsys, args, says):
    from frontier4d.cli import main

    monkeypatch.setattr(
        "frontier4d.evaluation.reproduce.data_dir", lambda: None
    )  # never a full run, whatever goes wrong
    bad = tmp_path / "bad.json"
    bad.write_text('{"grid": [1,', encoding="utf-8")
    args = [str(bad) if a == "BAD" else a for a in args]
    out = tmp_path / "rp"
    assert main(["reproduce", "--out", str(out), "--quick", *args]) == 1
    assert says in _error_line(capsys)  # one line: no "reproduce: houseexpo4 ..." before it
    assert not out.exists()


def test_reproduce_refuses_a_timing_folder_of_other_settings_before_any_step(tmp_path, monkeypatch):
    def evaluated(*args, **kwargs):
        raise _Measured

    monkeypatch.setattr("frontier4d.evaluation.reproduce.evaluate", evaluated)  # the first step runs this
    timing = tmp_path / "scalability_timing"
    scalability_study("64", "greedy", timing, **SMALL)  # rows and a record of 1 episode per size
    before = (timing / SCALABILITY_CSV).read_text()
    sets = MapSets(houseexpo4=("generated:1:small",), test37=(), scalability=())
    plan = Plan(1, 1, 1, 1, (64,), 2, 1)
    with pytest.raises(Frontier4DError, match="episodes=1, not 2"):
        reproduce(tmp_path, map_sets=sets, policies=["greedy"], plan=plan, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scalability_timing"]
    assert (timing / SCALABILITY_CSV).read_text() == before
