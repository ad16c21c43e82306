"""Given start poses (evaluate / oracle --starts, frontier4d.evaluation.starts): read, checked, recorded."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from frontier4d import cli
from frontier4d.errors import ConfigError
from frontier4d.evaluation import evaluate
from frontier4d.evaluation.starts import check_starts, normalise_starts, read_starts
from frontier4d.maps import load_map

MAP = "generated:0:small"


def _episodes(d: Path) -> list[list[str]]:
    return [ln.split(",") for ln in (d / "episodes.csv").read_text().splitlines()[1:]]


def test_read_starts_plain_and_episode_files(tmp_path) -> None:
    f = tmp_path / "s.csv"
    f.write_text("# my starts\nmap,x_m,y_m,theta_rad\n\na,1,2,0.5\nb, 3 ,4,-1\na,5,6,0\n")
    assert read_starts(f) == {"a": [(1.0, 2.0, 0.5), (5.0, 6.0, 0.0)], "b": [(3.0, 4.0, -1.0)]}
    e = tmp_path / "episodes.csv"  # one start per (map, trial), whatever the policies
    e.write_text(
        "map,policy,trial,start_x_m,start_y_m,start_theta_rad\n"
        "a,greedy,0,1,2,3\na,cost,0,1,2,3\na,greedy,1,4,5,6\n"
    )
    assert read_starts(e) == {"a": [(1.0, 2.0, 3.0), (4.0, 5.0, 6.0)]}


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("", "no starts"),
        ("map,x,y\n", "must be a header with the columns map, x_m, y_m, theta_rad"),
        ("map,x_m,y_m,theta_rad\n", "a header but no start"),
        ("map,x_m,y_m,theta_rad\na,1,two,0\n", "line 2: x_m, y_m, theta_rad must be numbers"),
        ("map,x_m,y_m,theta_rad\na,1,nan,0\n", "line 2: the pose must be finite"),
        ("map,x_m,y_m,theta_rad\na,1,2\n", "line 2 has 3 fields"),
        ("map,x_m,y_m,theta_rad\n,1,2,0\n", "line 2 names no map"),
    ],
)
def test_bad_starts_files_name_the_line(tmp_path, text, needle) -> None:
    f = tmp_path / "s.csv"
    f.write_text(text)
    with pytest.raises(ConfigError, match="starts file") as info:
        read_starts(f)
    assert needle in str(info.value)
    with pytest.raises(ConfigError, match="not found"):
        read_starts(tmp_path / "none.csv")


def test_starts_mappings_and_poses_are_checked() -> None:
    assert normalise_starts({"a": [[1, 2, 3]]}) == {"a": [(1.0, 2.0, 3.0)]}
    for bad in ({}, {"a": []}, {"a": [[1, 2]]}, {"a": [[1, 2, math.inf]]}, {"a": "xyz"}):
        with pytest.raises(ConfigError, match="starts"):
            normalise_starts(bad)
    occ = load_map(MAP)
    from frontier4d.config import SimConfig

    maps = {"m": occ}
    with pytest.raises(ConfigError, match="no start given for map"):
        check_starts({"other": [(1, 1, 0)]}, {"m": occ, "other": occ}, SimConfig(), 10)
    with pytest.raises(ConfigError, match="not among the maps of the run"):
        check_starts({"m": [(1, 1, 0)], "zz": [(1, 1, 0)]}, maps, SimConfig(), 10)
    with pytest.raises(
        ConfigError, match=r"start 0 of map 'm': start pose \(0.000, 0.000\) m is inside an obstacle"
    ):
        check_starts({"m": [(0.0, 0.0, 0.0)]}, maps, SimConfig(), 10)
    with pytest.raises(ConfigError, match="is outside the map"):
        check_starts({"m": [(1e6, 1.0, 0.0)]}, maps, SimConfig(), 10)
    with pytest.raises(ConfigError, match="at most 1"):
        check_starts({"m": [(1, 1, 0), (1, 1, 0)]}, maps, SimConfig(), 1)


def test_given_starts_reproduce_the_seeded_run_and_are_recorded(tmp_path, capsys) -> None:
    base = ["evaluate", "--maps", MAP, "--policies", "greedy", "--seed", "0", "--no-progress", "--no-figures"]
    seeded = tmp_path / "seeded"
    assert cli.main([*base, "--trials", "2", "--out", str(seeded)]) == 0
    given = tmp_path / "given"
    assert cli.main([*base, "--starts", str(seeded / "episodes.csv"), "--out", str(given)]) == 0
    # the same starts and the same seed: the same episodes, bit for bit (wall time aside)
    strip = lambda rows: sorted(r[:13] + r[14:] for r in rows)  # noqa: E731
    assert strip(_episodes(given)) == strip(_episodes(seeded))
    rec = json.loads((given / "run.json").read_text())
    assert len(rec["starts"]["generated-0-small"]) == 2 and rec["trials"] == 2
    assert "starts" not in json.loads((seeded / "run.json").read_text())
    capsys.readouterr()
    # a resume must give the same starts
    assert cli.main([*base, "--trials", "2", "--out", str(given)]) == 1
    assert (
        "holds results from given --starts (run.json), but this run draws seeded starts"
        in capsys.readouterr().err
    )
    assert cli.main([*base, "--starts", str(seeded / "episodes.csv"), "--out", str(seeded)]) == 1
    assert (
        "holds results from the seeded starts (run.json), but this run gives --starts"
        in capsys.readouterr().err
    )
    # the oracle plans from the same given starts, and oracle-ratio joins them
    orc = tmp_path / "oracle"
    oracle = ["oracle", "--maps", MAP, "--seed", "0", "--no-progress", "--out", str(orc)]
    assert cli.main([*oracle, "--starts", str(seeded / "episodes.csv"), "--eval", str(given)]) == 0
    assert "| generated-0-small | greedy | 2 |" in capsys.readouterr().out
    assert cli.main([*oracle, "--trials", "2"]) == 1
    assert "holds oracle tours for other start poses" in capsys.readouterr().err


def test_bad_starts_on_the_command_line(tmp_path, capsys) -> None:
    f = tmp_path / "s.csv"
    f.write_text("map,x_m,y_m,theta_rad\ngenerated-0-small,0,0,0\n")
    out = tmp_path / "o"
    base = ["evaluate", "--maps", MAP, "--policies", "greedy", "--out", str(out), "--no-progress"]
    assert cli.main([*base, "--starts", str(f)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "start 0 of map 'generated-0-small'" in err[0] and "inside an obstacle" in err[0]
    assert not out.exists()
    with pytest.raises(SystemExit) as info:
        cli.main([*base, "--starts", str(f), "--trials", "3"])
    assert info.value.code == 2 and "not allowed with argument" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="give either trials or starts"):
        evaluate([MAP], "greedy", 3, 0, out_dir=out, starts=str(f))


def test_a_trial_column_places_each_pose_at_its_trial(tmp_path) -> None:
    f = tmp_path / "s.csv"
    # rows in completion order (as a resumed or multi-worker episodes.csv has them), with a BOM
    f.write_text(
        "\ufeffmap,trial,x_m,y_m,theta_rad\na,2,3,3,0\na,0,1,1,0\nb,0,9,9,0\na,1,2,2,0\na,0,1,1,0\n",
        encoding="utf-8",
    )
    assert read_starts(f) == {
        "a": [(1.0, 1.0, 0.0), (2.0, 2.0, 0.0), (3.0, 3.0, 0.0)],
        "b": [(9.0, 9.0, 0.0)],
    }
    for text, needle in (
        ("map,trial,x_m,y_m,theta_rad\na,0,1,1,0\na,2,3,3,0\n", "map 'a' has no start for trial 1"),
        ("map,trial,x_m,y_m,theta_rad\na,0,1,1,0\na,0,2,1,0\n", "line 3: trial 0 of map 'a' starts at"),
        ("map,trial,x_m,y_m,theta_rad\na,-1,1,1,0\n", "trial must be an integer >= 0, got '-1'"),
    ):
        f.write_text(text)
        with pytest.raises(ConfigError, match="starts file") as info:
            read_starts(f)
        assert needle in str(info.value)


def test_a_shuffled_episodes_file_gives_each_trial_its_own_start(tmp_path, capsys) -> None:
    base = ["evaluate", "--maps", MAP, "--policies", "greedy", "--seed", "0", "--no-progress", "--no-figures"]
    seeded = tmp_path / "seeded"
    assert cli.main([*base, "--trials", "3", "--out", str(seeded)]) == 0
    lines = (seeded / "episodes.csv").read_text().splitlines()
    shuffled = tmp_path / "shuffled.csv"
    shuffled.write_text("\n".join([lines[0], *reversed(lines[1:])]) + "\n")
    given = tmp_path / "given"
    assert cli.main([*base, "--starts", str(shuffled), "--out", str(given)]) == 0
    key = lambda rows: sorted((r[2], r[4:7], r[8]) for r in rows)  # noqa: E731  trial, start, path
    assert key(_episodes(given)) == key(_episodes(seeded))
    capsys.readouterr()


def test_too_many_starts_say_so() -> None:
    from frontier4d.evaluation.starts import starts_trials

    assert starts_trials({"a": [(0, 0, 0)] * 3, "b": [(0, 0, 0)]}, 5) == 3
    with pytest.raises(ConfigError, match="starts for map 'a': 3 poses, at most 2"):
        starts_trials({"a": [(0, 0, 0)] * 3}, 2)


def test_the_oracle_must_share_the_evaluations_starts_and_goal(tmp_path, capsys) -> None:
    base = ["evaluate", "--maps", MAP, "--policies", "greedy", "--seed", "0", "--no-progress", "--no-figures"]
    seeded = tmp_path / "seeded"
    assert cli.main([*base, "--trials", "1", "--out", str(seeded)]) == 0
    given = tmp_path / "given"
    assert cli.main([*base, "--starts", str(seeded / "episodes.csv"), "--out", str(given)]) == 0
    capsys.readouterr()
    oracle = ["oracle", "--maps", MAP, "--seed", "0", "--no-progress"]
    # seeded oracle against a given-starts evaluation: refused before any tour is planned
    orc = tmp_path / "orc"
    assert cli.main([*oracle, "--trials", "1", "--out", str(orc), "--eval", str(given)]) == 1
    assert "ran from given --starts but the oracle tours" in capsys.readouterr().err and not orc.exists()
    assert cli.main([*oracle, "--trials", "1", "--out", str(orc)]) == 0
    assert cli.main(["oracle-ratio", str(given), str(orc), "--no-figures"]) == 1
    assert "from other start poses" in capsys.readouterr().err
    # another goal: the ratio would compare a 50% run with a 95% tour
    half = tmp_path / "half"
    assert cli.main([*base, "--trials", "1", "--env", "explored_ratio_goal=0.5", "--out", str(half)]) == 0
    capsys.readouterr()
    assert cli.main(["oracle-ratio", str(half), str(orc), "--no-figures"]) == 1
    assert "explored_ratio_goal=0.5 but the oracle tours" in capsys.readouterr().err
    assert cli.main([*oracle, "--trials", "1", "--out", str(tmp_path / "o2"), "--eval", str(half)]) == 1
    assert "--coverage 0.5" in capsys.readouterr().err
