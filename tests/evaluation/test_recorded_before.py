"""A run recorded before a config field existed resumes with the field's old behaviour, and only then."""

from __future__ import annotations

import dataclasses
import json

import pytest

from frontier4d.config import RECORDED_BEFORE, EnvConfig, to_dict, with_recorded_before
from frontier4d.evaluation import EvaluationError, evaluate
from frontier4d.evaluation.reproduce import COMMITTED_RULES

MAP = ["generated:3:small"]
OLD_RULES = dataclasses.replace(EnvConfig(max_decisions=5), **COMMITTED_RULES)


def _strip(d: dict, paths) -> dict:
    d = json.loads(json.dumps(d))
    for path in paths:
        *parents, leaf = path.split(".")
        node = d
        for k in parents:
            node = node[k]
        del node[leaf]
    return d


def test_every_listed_field_exists_and_filling_restores_a_record():
    full = to_dict(EnvConfig())
    stripped = _strip(full, RECORDED_BEFORE)
    filled = with_recorded_before(stripped)
    for path, value in RECORDED_BEFORE.items():
        node = filled
        for k in path.split("."):
            node = node[k]
        assert node == value
    assert with_recorded_before(full) == full  # present fields are kept
    sim = with_recorded_before(_strip(full["sim"], ["explorable"]), "sim.")
    assert sim["explorable"] == "reachable"
    assert with_recorded_before(None) is None


def test_an_old_record_resumes_with_the_old_rules_and_is_refused_with_the_new(tmp_path):
    out = tmp_path / "ev"
    evaluate(MAP, ["greedy"], 1, 0, out_dir=out, env_config=OLD_RULES, progress=False)
    run = json.loads((out / "run.json").read_text())
    run["env_config"] = _strip(run["env_config"], RECORDED_BEFORE)  # as written before the fields
    (out / "run.json").write_text(json.dumps(run))
    evaluate(MAP, ["greedy"], 2, 0, out_dir=out, env_config=OLD_RULES, progress=False)  # resumes
    with pytest.raises(EvaluationError, match="blacklist"):
        evaluate(MAP, ["greedy"], 3, 0, out_dir=out, env_config=EnvConfig(max_decisions=5), progress=False)
