"""The command line's parser: no abbreviated options, unknown arguments reported with the usage of the
subcommand at fault; episodes recorded twice count once; evaluate-report checks run.json first."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from frontier4d import cli


def _usage_error(capsys, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as info:
        cli.main(argv)
    assert info.value.code == 2
    return capsys.readouterr().err


def test_abbreviated_options_are_refused(capsys) -> None:
    err = _usage_error(capsys, ["bench", "sim", "--jso"])
    assert "unrecognized arguments: --jso" in err


@pytest.mark.parametrize(
    ("argv", "usage"),
    [
        (["maps", "info", "a", "b"], "usage: frontier4d maps info"),
        (["evaluate", "--maps", "x", "--out", "d", "--bogus"], "usage: frontier4d evaluate"),
        (["compare", "d", "--policies", "x", "--bogus"], "usage: frontier4d compare"),
        (["maps", "--bogus", "info", "x"], "usage: frontier4d maps [-h]"),
        (["--bogus"], "usage: frontier4d [-h]"),
    ],
)
def test_unknown_arguments_show_the_subcommands_usage(capsys, argv, usage) -> None:
    err = _usage_error(capsys, argv)
    assert err.startswith(usage) and "frontier4d: error: unrecognized arguments" in err


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ev") / "ev"
    argv = ["evaluate", "--maps", "generated:0:small", "--policies", "greedy,random", "--trials", "2"]
    assert cli.main([*argv, "--out", str(out), "--no-progress", "--no-figures"]) == 0
    return out


def test_an_episode_recorded_twice_counts_once_with_a_warning(run_dir, tmp_path, capsys) -> None:
    from frontier4d.evaluation import read_episodes

    rows = list(csv.reader((run_dir / "episodes.csv").open()))
    i = rows[0].index("path_length_m")
    first = [list(r) for r in rows[1:]]
    for r in first:  # the earlier copies differ: the last copy must win
        r[i] = "999.0"
    doubled = tmp_path / "episodes.csv"
    with doubled.open("w", newline="") as f:
        csv.writer(f).writerows([rows[0], *first, *rows[1:]])
    with pytest.warns(UserWarning, match="4 episode\\(s\\) recorded twice"):
        again = read_episodes(doubled)
    assert len(again) == 4 and again == read_episodes(run_dir / "episodes.csv")
    capsys.readouterr()
    assert cli.main(["compare", str(doubled), "--policies", "random"]) == 0
    out = capsys.readouterr()
    assert "| random | greedy | 1 | 2 of 2 |" in out.out and "recorded twice" in out.err


def test_evaluate_report_checks_the_run_record_before_writing(run_dir, tmp_path, capsys) -> None:
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(run_dir, bad)
    for f in ("summary.csv", "summary.md"):
        (bad / f).unlink(missing_ok=True)
    (bad / "run.json").write_text("{bad")
    assert cli.main(["evaluate-report", str(bad)]) == 1
    assert "unreadable run record" in capsys.readouterr().err
    assert not (bad / "summary.csv").exists() and not (bad / "summary.md").exists()
    assert cli.main(["evaluate-report", str(bad), "--no-figures"]) == 0  # no figures: no goal needed
    assert (bad / "summary.csv").is_file()


def test_every_benchmark_says_quick_and_machine(capsys, monkeypatch) -> None:
    """bench's JSON carries ``quick`` and ``machine`` whatever the benchmark returns (a stand-in here:
    the timed benchmarks themselves are not tests)."""
    import json
    import sys
    import types

    fake = types.SimpleNamespace(run=lambda quick=False: {"benchmark": "sim", "cases": []})
    monkeypatch.setitem(sys.modules, "frontier4d.bench.sim", fake)
    assert cli.main(["bench", "sim", "--quick", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["quick"] is True and set(out["machine"]) == {"python", "cpu_count", "processor"}
