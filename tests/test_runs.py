"""``frontier4d.runs.RunFolder``: the run folder every command writes (made before any work, its record
checked on resume naming the fields that differ, atomic records, append-only streams)."""

from __future__ import annotations

import json

import pytest

from frontier4d.errors import CheckpointError, ConfigError
from frontier4d.evaluation.records import EvaluationError
from frontier4d.runs import CONFIG_JSON, RunFolder, record_differences


def test_create_and_refuse_a_file(tmp_path) -> None:
    folder = RunFolder(tmp_path / "a" / "b", "team folder").create()
    assert folder.path.is_dir()
    (tmp_path / "f").write_text("x")
    with pytest.raises(EvaluationError, match="exists and is not a folder"):
        RunFolder(tmp_path / "f", error=EvaluationError).create()
    with pytest.raises(ConfigError, match="run: .*/f is a file, not a folder"):
        RunFolder(tmp_path / "f" / "run").check_can_create()
    assert not (tmp_path / "f" / "run").exists()


def test_a_resumed_record_must_match_and_every_difference_is_named(tmp_path) -> None:
    folder = RunFolder(tmp_path, error=EvaluationError)
    record = {"seed": 0, "env": {"sim": {"laser_range_m": 3.5}}, "trials": 2}
    assert folder.resume_record("run.json", record, ("seed", "env")) is None
    folder.write_record("run.json", record)
    assert (tmp_path / "run.json").read_text() == json.dumps(record, indent=2) + "\n"
    assert not list(tmp_path.glob("*.tmp"))
    assert folder.resume_record("run.json", {**record, "trials": 5}, ("seed", "env")) == record
    other = {"seed": 1, "env": {"sim": {"laser_range_m": 4.0}}, "trials": 2}
    with pytest.raises(
        EvaluationError, match=r"seed: 0 then, 1 now; env.sim.laser_range_m: 3.5 then, 4.0 now"
    ):
        folder.resume_record("run.json", other, ("seed", "env"))
    assert record_differences(record, other, ("trials",)) == []
    (tmp_path / "bad.json").write_text("[1]")
    with pytest.raises(EvaluationError, match="bad.json: not the record of a run"):
        folder.read_record("bad.json", "the record of a run")


def test_resume_records_and_new_runs(tmp_path) -> None:
    folder = RunFolder(tmp_path / "run")
    with pytest.raises(CheckpointError, match="holds no config.json of a training run"):
        folder.read_resume_record(CONFIG_JSON, "a training run", ("seed",))
    folder.create().write_record(CONFIG_JSON, {"kind": "imitate", "seed": True}, newline=False)
    with pytest.raises(ConfigError, match="already holds a run \\(config.json\\); use --resume"):
        folder.check_new(CONFIG_JSON)
    with pytest.raises(CheckpointError, match="is not a training run \\(kind 'imitate'\\)"):
        folder.read_resume_record(CONFIG_JSON, "a training run", ("seed",), kind="train")
    with pytest.raises(CheckpointError, match="bad or missing seed, maps"):
        folder.read_resume_record(CONFIG_JSON, "an imitation run", {"seed": int, "maps": list})
    (tmp_path / "run" / CONFIG_JSON).write_text("{")
    with pytest.raises(CheckpointError, match="config.json is unreadable"):
        folder.read_resume_record(CONFIG_JSON, "a training run")


def test_streams_append_one_line_at_a_time(tmp_path) -> None:
    folder = RunFolder(tmp_path)
    for rows in ([1, 2], [3, 4]):
        with folder.append_csv("rows.csv", ("a", "b")) as out:
            out.write_cells(rows)
    assert (tmp_path / "rows.csv").read_text() == "a,b\n1,2\n3,4\n"
    with folder.append_jsonl("m.jsonl") as out:
        out.write({"x": 1})
        assert out.size() == len('{"x": 1}\n')
    with folder.append_jsonl("m.jsonl", fresh=True) as out:
        out.write({"y": 2})
    assert (tmp_path / "m.jsonl").read_text() == '{"y": 2}\n'
