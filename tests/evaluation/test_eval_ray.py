"""The harness on Ray actors (the optional ``ray`` extra): a local run's rows and traces, clear errors."""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest

from frontier4d.cli import main
from frontier4d.config import EnvConfig
from frontier4d.errors import ConfigError
from frontier4d.evaluation import evaluate, read_episodes
from frontier4d.evaluation.records import trace_path

SMALL = ["generated:3:small", "generated:4:small"]
CFG = dataclasses.replace(EnvConfig(), max_decisions=200)


def _rows(out):
    return sorted(
        ({k: v for k, v in r.items() if k != "wall_s"} for r in read_episodes(out / "episodes.csv")),
        key=lambda r: (r["map"], r["policy"], r["trial"]),
    )


@pytest.mark.ray
def test_ray_actors_give_the_rows_and_traces_of_a_local_run(tmp_path):
    pytest.importorskip("ray")
    kw = dict(env_config=CFG, progress=False, trace_trials=1)
    a = evaluate(SMALL, ["greedy", "random"], 2, 5, out_dir=tmp_path / "a", **kw)
    on_ray = dict(workers=2, out_dir=tmp_path / "b", ray_address="local", **kw)
    b = evaluate(SMALL, ["greedy", "random"], 2, 5, **on_ray)
    ra, rb = _rows(a), _rows(b)
    assert len(ra) == 8 and ra == rb
    assert any(r["success"] == "1" for r in rb)
    for m in ("generated-3-small", "generated-4-small"):
        for p in ("greedy", "random"):
            assert not trace_path(b, m, p, 1).exists()  # trace_trials=1 keeps trial 0's only
            t1, t2 = np.load(trace_path(a, m, p, 0)), np.load(trace_path(b, m, p, 0))
            for k in ("trajectory", "decision_points", "explored_curve", "start_pose"):
                np.testing.assert_array_equal(t1[k], t2[k])
    # resuming on Ray adds only the missing episodes
    c = evaluate(SMALL, ["greedy", "random"], 3, 5, **on_ray)
    rc = _rows(c)
    assert len(rc) == 12 and [r for r in rc if r["trial"] != "2"] == ra


def test_without_ray_installed_one_clear_error_and_no_files(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    with pytest.raises(ConfigError, match=r"frontier4d\[ray\]"):
        evaluate(SMALL, ["greedy"], 1, 0, out_dir=tmp_path / "x", ray_address="local", progress=False)
    assert not (tmp_path / "x").exists()
    code = main(
        ["evaluate", "--maps", SMALL[0], "--policies", "greedy", "--trials", "1"]
        + ["--out", str(tmp_path / "y"), "--ray", "local", "--no-progress", "--no-figures"]
    )
    err = capsys.readouterr().err
    assert code != 0 and "frontier4d: error:" in err and "frontier4d[ray]" in err and "Traceback" not in err
    assert not (tmp_path / "y").exists()


@pytest.mark.parametrize("ray_installed", [True, False], ids=["ray", "no-ray"])
@pytest.mark.parametrize("address", ["", "   ", 3])
def test_a_bad_ray_address_is_refused(tmp_path, monkeypatch, address, ray_installed):
    # a malformed address is the user's mistake whether or not the extra is installed
    if not ray_installed:
        monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ConfigError, match="Ray address"):
        evaluate(SMALL, ["greedy"], 1, 0, out_dir=tmp_path / "x", ray_address=address, progress=False)
    assert not (tmp_path / "x").exists()


def test_reproduce_without_ray_fails_before_any_step(tmp_path, monkeypatch):
    from frontier4d.evaluation.reproduce import reproduce

    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ConfigError, match=r"frontier4d\[ray\]"):
        reproduce(tmp_path / "r", quick=True, policies=["greedy"], ray_address="local", progress=False)
    assert not (tmp_path / "r").exists()


@pytest.mark.ray
def test_an_unreachable_cluster_is_one_clear_error_and_no_files(tmp_path):
    pytest.importorskip("ray")
    from frontier4d.evaluation import EvaluationError

    with pytest.raises(EvaluationError, match="no Ray cluster answers at '127.0.0.1:1'"):
        evaluate(SMALL, ["greedy"], 1, 0, out_dir=tmp_path / "x", ray_address="127.0.0.1:1", progress=False)
    assert not (tmp_path / "x").exists()
