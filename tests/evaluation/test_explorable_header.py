"""Every summary says which free cells its explored ratio counted (SimConfig.explorable)."""

from __future__ import annotations

import json

from frontier4d.config import EnvConfig, SimConfig, to_dict
from frontier4d.evaluation.summary import explored_goal_text


def test_header_names_the_definition(tmp_path):
    assert "reachable free cells" in explored_goal_text(tmp_path)  # no run.json: the paper's definition
    env = EnvConfig(sim=SimConfig(explorable="observable"), explored_ratio_goal=0.9)
    (tmp_path / "run.json").write_text(json.dumps({"env_config": to_dict(env)}))
    text = explored_goal_text(tmp_path)
    assert text.startswith("90% of the observable free cells")
    (tmp_path / "run.json").write_text(json.dumps({"env_config": to_dict(EnvConfig())}))
    assert explored_goal_text(tmp_path).startswith("95% of the reachable free cells")


def test_an_unreadable_run_record_is_said_not_raised(tmp_path):
    (tmp_path / "run.json").write_text("{bad")
    assert "unreadable" in explored_goal_text(tmp_path)
