"""--env FIELD=VALUE (overrides.override): the environment settings of evaluate, demo and oracle, recorded
in run.json / oracle.json and checked on resume and by oracle-ratio."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from frontier4d import cli
from frontier4d.config import EnvConfig
from frontier4d.errors import ConfigError
from frontier4d.overrides import override


def test_override_sets_nested_fields_and_validates() -> None:
    c = override(
        EnvConfig(), ["sim.laser_range_m=4", "explored_ratio_goal=0.9", "sim.start_rotation_scan=false"]
    )
    assert (c.sim.laser_range_m, c.explored_ratio_goal, c.sim.start_rotation_scan) == (4.0, 0.9, False)
    assert isinstance(c.sim.laser_range_m, float)  # `=4` and `=4.0` are one setting
    assert override(EnvConfig(), []) == EnvConfig()
    assert c.sim.laser_fov_deg == EnvConfig().sim.laser_fov_deg  # the others untouched


@pytest.mark.parametrize(
    ("item", "needle"),
    [
        ("sim.laser_range_m", "expected FIELD=VALUE"),
        (".x=1", "expected FIELD=VALUE"),
        ("sim=3", "EnvConfig.sim is a config; set one of its fields (sim.meter2pixel"),
        ("sim.nope=1", "SimConfig has no field 'nope'"),
        ("nope=1", "EnvConfig has no field 'nope'"),
        ("max_decisions.x=1", "EnvConfig.max_decisions is not a config with fields"),
        ("sim.laser_range_m=abc", "SimConfig.laser_range_m must be a float, got 'abc'"),
        ("sim.laser_range_m=-1", "SimConfig.laser_range_m must be finite and > 0"),
        ("sim.laser_range_m=Infinity", "SimConfig.laser_range_m must be a float, got 'Infinity'"),
        ("sim.laser_noise_sigma_m=NaN", "laser_noise_sigma_m must be a float"),
        ("sim.linear_step_m=1e999", "SimConfig.linear_step_m must be finite and > 0, got inf"),
        ("sim.outer_pad_cells=-1", "SimConfig.outer_pad_cells must be >= 0"),
        ("sim.meter2pixel=1.5", "SimConfig.meter2pixel must be an int"),
        ("explored_ratio_goal=2", "explored_ratio_goal must be in (0, 1]"),
    ],
)
def test_override_errors_name_the_flag_and_the_field(item, needle) -> None:
    with pytest.raises(ConfigError) as info:
        override(EnvConfig(), [item], flag="--env")
    assert needle in str(info.value) and str(info.value).startswith("--env ")


def _evaluate(out: Path, *extra: str) -> int:
    argv = ["evaluate", "--maps", "generated:0:small", "--policies", "greedy", "--trials", "1", "--seed", "0"]
    return cli.main([*argv, "--out", str(out), "--no-progress", "--no-figures", *extra])


def test_evaluate_records_the_env_refuses_another_on_resume_and_the_oracle_checks_it(
    tmp_path, capsys
) -> None:
    ev = tmp_path / "eval"
    assert _evaluate(ev, "--env", "sim.laser_range_m=3") == 0
    assert json.loads((ev / "run.json").read_text())["env_config"]["sim"]["laser_range_m"] == 3.0
    plain = tmp_path / "plain"
    assert _evaluate(plain) == 0
    row = lambda d: (d / "episodes.csv").read_text().splitlines()[1]  # noqa: E731
    assert row(ev) != row(plain)  # a longer laser explores differently
    capsys.readouterr()
    assert _evaluate(ev, "--env", "sim.laser_range_m=3.0") == 0  # the same setting: resumed, nothing new
    assert _evaluate(ev) == 1
    assert "laser_range_m" in capsys.readouterr().err
    # the oracle of another laser is refused before any tour is planned, and by oracle-ratio
    base = ["oracle", "--maps", "generated:0:small", "--trials", "1", "--seed", "0", "--no-progress"]
    orc = tmp_path / "oracle"
    assert cli.main([*base, "--out", str(orc), "--eval", str(ev)]) == 1
    err = capsys.readouterr().err
    assert "ran with sim.laser_range_m=3.0 but the oracle tours" in err and not orc.exists()
    assert cli.main([*base, "--out", str(orc)]) == 0
    capsys.readouterr()
    assert cli.main(["oracle-ratio", str(ev), str(orc), "--no-figures"]) == 1
    assert "sim.laser_range_m" in capsys.readouterr().err
    assert cli.main(["oracle-ratio", str(plain), str(orc), "--no-figures"]) == 0
    orc3 = tmp_path / "oracle3"
    assert cli.main([*base, "--out", str(orc3), "--env", "sim.laser_range_m=3", "--eval", str(ev)]) == 0
    assert "generated-0-small | greedy | 1 |" in capsys.readouterr().out
    assert cli.main([*base, "--out", str(orc3), "--env", "explored_ratio_goal=0.9"]) == 1
    assert "the oracle takes only simulator settings" in capsys.readouterr().err


def test_evaluate_and_demo_bad_env_are_one_line(tmp_path, capsys) -> None:
    assert _evaluate(tmp_path / "e", "--env", "sim.nope=1") == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "SimConfig has no field 'nope'" in err[0] and not (tmp_path / "e").exists()
    demo = ["demo", "--map", "generated:0:small", "--policy", "greedy", "--out", str(tmp_path / "d")]
    assert cli.main([*demo, "--env", "sim.laser_fov_deg=x"]) == 1
    assert "laser_fov_deg" in capsys.readouterr().err and not (tmp_path / "d").exists()
    assert cli.main([*demo, "--env", "sim.laser_fov_deg=360"]) == 0
    assert json.loads((tmp_path / "d" / "episode.json").read_text())["env"] == ["sim.laser_fov_deg=360"]


def test_an_error_names_the_item_at_fault() -> None:
    with pytest.raises(ConfigError) as info:
        override(EnvConfig(), ["sim.laser_range_m=4", "sim.laser_fov_deg=400", "explored_ratio_goal=0.9"])
    assert str(info.value).startswith("--env sim.laser_fov_deg=400: ") and "laser_range_m=4" not in str(
        info.value
    )
