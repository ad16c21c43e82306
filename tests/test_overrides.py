"""The KEY=VALUE grammars of --env, --set and --option, parsed by one module (frontier4d.overrides)."""

from __future__ import annotations

import math

import pytest

from frontier4d.config import EnvConfig
from frontier4d.errors import ConfigError
from frontier4d.learning.dqn import DQNConfig
from frontier4d.overrides import apply_set, option_value, override, parse_value, set_value, split_item


def test_split_item_names_the_flag_and_the_item() -> None:
    assert split_item("sim.laser_range_m=4", "--env", "FIELD=VALUE") == (["sim", "laser_range_m"], "4")
    assert split_item("a=b=c", "--env", "FIELD=VALUE") == (["a"], "b=c")
    for bad in ("novalue", "=3", "sim.=3", ".x=1"):
        with pytest.raises(ConfigError, match=rf"--env '{bad}': expected FIELD=VALUE"):
            split_item(bad, "--env", "FIELD=VALUE")


def test_the_three_value_grammars() -> None:
    # --env: JSON without NaN / Infinity, else the text
    assert parse_value("4") == 4 and parse_value("true") is True and parse_value("[1, 2]") == [1, 2]
    assert parse_value("NaN") == "NaN" and parse_value("Infinity") == "Infinity"
    assert parse_value("abc") == "abc"
    # --set: JSON as json reads it (NaN too), else the text
    assert math.isnan(set_value("NaN")) and set_value("3") == 3 and set_value("x") == "x"
    # --option: JSON, else a number as Python writes it, else the text
    assert [option_value(v) for v in (".5", "+3", "05", "0.5", "abc")] == [0.5, 3, 5, 0.5, "abc"]


def test_env_override_is_dotted_and_typed_by_the_config() -> None:
    cfg = override(EnvConfig(), ["sim.laser_range_m=4", "sim.laser_fov_deg=360"])
    assert cfg.sim.laser_range_m == 4.0 and isinstance(cfg.sim.laser_range_m, float)
    assert cfg.sim.laser_fov_deg == 360.0
    with pytest.raises(ConfigError, match="has no field 'nope'"):
        override(EnvConfig(), ["sim.nope=1"])
    with pytest.raises(ConfigError, match="is a config; set one of its fields"):
        override(EnvConfig(), ["sim=1"])
    with pytest.raises(ConfigError, match=r"--env sim.laser_range_m=NaN"):
        override(EnvConfig(), ["sim.laser_range_m=NaN"])


def test_set_checks_the_type_of_the_default() -> None:
    cfg = apply_set(DQNConfig(), ["n_step=3", "learning_rate=1"])
    assert cfg.n_step == 3 and cfg.learning_rate == 1.0 and isinstance(cfg.learning_rate, float)
    with pytest.raises(ConfigError, match=r"--set n_step=1.5: expected an integer, like the default 1"):
        apply_set(DQNConfig(), ["n_step=1.5"])
    with pytest.raises(ConfigError, match="--set: unknown DQNConfig field 'nope'"):
        apply_set(DQNConfig(), ["nope=1"])
    with pytest.raises(ConfigError, match="--set expects FIELD=VALUE, got 'n_step'"):
        apply_set(DQNConfig(), ["n_step"])
