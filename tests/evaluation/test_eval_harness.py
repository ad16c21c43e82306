"""The evaluation harness on a fake env: seeding, streaming, resume, failures, errors, summary, figures."""

from __future__ import annotations

import csv
import dataclasses
import json
import subprocess
import sys

import eval_fakes
import numpy as np
import pytest
from eval_fakes import BACKEND

from frontier4d.config import EnvConfig
from frontier4d.errors import ConfigError, MapError
from frontier4d.evaluation import (
    COLUMNS,
    EvaluationError,
    evaluate,
    make_figures,
    read_episodes,
    summarize,
    summarize_rows,
    trial_seeds,
)
from frontier4d.evaluation.records import format_row, trace_path

CFG = EnvConfig(max_decisions=20)


def _run(tmp_path, maps=("ok:1", "ok:2"), policies=("first", "rand"), trials=3, seed=7, workers=1, **kw):
    return evaluate(
        list(maps),
        list(policies),
        trials,
        seed,
        workers=workers,
        out_dir=tmp_path,
        env_config=kw.pop("env_config", CFG),
        progress=False,
        backend=BACKEND,
        **kw,
    )


def _rows(out, drop=("wall_s",)):
    rows = read_episodes(out / "episodes.csv")
    return [{k: v for k, v in r.items() if k not in drop} for r in rows]


def _by_key(rows):
    return {(r["map"], r["policy"], r["trial"]): r for r in rows}


def test_trial_seeds_depend_only_on_seed_map_trial():
    a, b = trial_seeds(3, "m", 1), trial_seeds(3, "m", 1)
    assert a.env_seed == b.env_seed and a.policy_seed == b.policy_seed
    assert a.start_rng().random() == b.start_rng().random()
    others = [trial_seeds(4, "m", 1), trial_seeds(3, "n", 1), trial_seeds(3, "m", 2)]
    assert all(o.env_seed != a.env_seed for o in others)
    assert all(o.start_rng().random() != a.start_rng().random() for o in others)
    # the three streams of one trial are distinct
    assert a.env_seed != a.policy_seed
    with pytest.raises(ConfigError):
        trial_seeds(-1, "m", 0)


def test_rows_columns_and_same_starts_for_every_policy(tmp_path):
    out = _run(tmp_path)
    rows = read_episodes(out / "episodes.csv")
    assert len(rows) == 2 * 2 * 3
    assert tuple(rows[0]) == COLUMNS
    for m in ("ok-1", "ok-2"):
        for t in range(3):
            group = [r for r in rows if r["map"] == m and r["trial"] == str(t)]
            assert {r["policy"] for r in group} == {"first", "rand"}
            starts = {
                (r["start_x_m"], r["start_y_m"], r["start_theta_rad"], r["env_seed"], r["policy_seed"])
                for r in group
            }
            assert len(starts) == 1  # same start, noise and policy seed for every policy
    for r in rows:
        assert r["success"] == "1" and r["termination"] == "goal" and r["error"] == ""
        assert float(r["path_length_m"]) <= float(r["total_path_m"])
        assert float(r["explored_ratio"]) >= 0.95
        assert int(r["steps"]) == 3 * int(r["decisions"])
        assert r["seed"] == "7"
    # the start of (map, trial) is the documented derivation
    r0 = next(r for r in rows if r["map"] == "ok-1" and r["trial"] == "2")
    occ = eval_fakes.fake_load_map("ok:1", 16)
    pose = eval_fakes.fake_sample_start(occ, None, trial_seeds(7, "ok-1", 2).start_rng())
    assert float(r0["start_x_m"]) == pose[0] and float(r0["start_theta_rad"]) == pose[2]


def test_same_seed_identical_rows_and_traces_across_workers(tmp_path):
    a = _run(tmp_path / "a", trials=2)
    b = _run(tmp_path / "b", trials=2, workers=2)  # spawn-ed worker processes
    ra, rb = _by_key(_rows(a)), _by_key(_rows(b))
    assert ra == rb
    t1 = np.load(trace_path(a, "ok-2", "rand", 1))
    t2 = np.load(trace_path(b, "ok-2", "rand", 1))
    for k in ("trajectory", "decision_points", "explored_curve", "start_pose"):
        np.testing.assert_array_equal(t1[k], t2[k])
    assert t1["trajectory"].shape[1] == 3 and t1["explored_curve"].shape[1] == 2
    c = _run(tmp_path / "c", trials=2, seed=8)
    assert _by_key(_rows(c)) != ra


def test_extending_a_run_keeps_earlier_episodes(tmp_path):
    small = _rows(_run(tmp_path / "s", maps=("ok:1",), policies=("rand",), trials=2))
    big = _by_key(_rows(_run(tmp_path / "b", maps=("ok:2", "ok:1"), policies=("first", "rand"), trials=4)))
    for r in small:
        assert big[(r["map"], r["policy"], r["trial"])] == r


def test_resume_after_partial_line_no_duplicates(tmp_path):
    ref = _rows(_run(tmp_path / "ref"))
    out = tmp_path / "cut"
    _run(out)
    path = out / "episodes.csv"
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:5]) + lines[5][: len(lines[5]) // 2])  # 4 rows + a torn line
    assert len(read_episodes(path)) == 4
    _run(out)
    rows = _rows(out)
    assert len(rows) == len(ref)
    assert len({(r["map"], r["policy"], r["trial"]) for r in rows}) == len(rows)
    assert _by_key(rows) == _by_key(ref)
    assert path.read_text().count("\n") == len(ref) + 1


def test_interrupted_run_resumes(tmp_path, monkeypatch):
    monkeypatch.setattr(eval_fakes, "_resets", 0)
    monkeypatch.setattr(eval_fakes, "INTERRUPT_AFTER", 5)
    with pytest.raises(KeyboardInterrupt):
        _run(tmp_path)
    assert len(read_episodes(tmp_path / "episodes.csv")) == 5
    monkeypatch.setattr(eval_fakes, "INTERRUPT_AFTER", None)
    _run(tmp_path)
    rows = _rows(tmp_path)
    assert len(rows) == 12 and len(_by_key(rows)) == 12
    assert _by_key(rows) == _by_key(_rows(_run(tmp_path / "ref")))


def test_failures_and_exceptions_are_recorded(tmp_path):
    out = _run(tmp_path, maps=("ok:1", "dead:1", "stuck:1", "boom:1"), policies=("first",), trials=2)
    rows = read_episodes(out / "episodes.csv")
    assert len(rows) == 8
    term = {r["map"]: r for r in rows if r["trial"] == "0"}
    assert term["ok-1"]["termination"] == "goal" and term["ok-1"]["success"] == "1"
    assert term["dead-1"]["termination"] == "no_frontier" and term["dead-1"]["success"] == "0"
    assert term["dead-1"]["path_length_m"] == "" and 0.6 <= float(term["dead-1"]["explored_ratio"]) < 0.95
    assert term["stuck-1"]["termination"] == "decision_limit" and term["stuck-1"]["decisions"] == "20"
    boom = term["boom-1"]
    assert boom["termination"] == "error" and boom["success"] == "0"
    assert boom["error"].startswith("RuntimeError: kaboom second line") and "\n" not in boom["error"]
    assert boom["start_x_m"] != ""
    s = {(x.map, x.policy): x for x in summarize(out)}
    assert s[("boom-1", "first")].n_error == 2 and s[("boom-1", "first")].success_rate == 0.0
    assert s[("ok-1", "first")].success_rate == 1.0


def test_bad_arguments(tmp_path):
    with pytest.raises(ConfigError, match="unknown policy 'nope'"):
        _run(tmp_path, policies=("first", "nope"))
    with pytest.raises(ConfigError, match="trials"):
        _run(tmp_path, trials=0)
    with pytest.raises(ConfigError, match="workers"):
        _run(tmp_path, workers=0)
    with pytest.raises(ConfigError, match="seed"):
        _run(tmp_path, seed=-3)
    with pytest.raises(ConfigError, match="no policy"):
        _run(tmp_path, policies=())
    with pytest.raises(MapError, match="missing:x"):
        _run(tmp_path, maps=("ok:1", "missing:x"))
    with pytest.raises(MapError, match="share the name"):
        _run(tmp_path, maps=("ok:1", "ok-1"))
    with pytest.raises(ConfigError, match="policy_kwargs"):
        _run(tmp_path, policy_kwargs={"other": {}})
    assert not (tmp_path / "episodes.csv").exists()


def test_other_seed_or_config_in_same_dir_is_refused(tmp_path):
    _run(tmp_path, trials=1)
    with pytest.raises(EvaluationError, match="--seed 7"):
        _run(tmp_path, trials=1, seed=8)
    with pytest.raises(EvaluationError, match="max_decisions"):
        _run(tmp_path, trials=1, env_config=dataclasses.replace(CFG, max_decisions=5))
    _run(tmp_path, maps=("ok:1#alias", "ok:2"), trials=1)  # the same maps under other specs: fine
    with pytest.raises(EvaluationError, match="different grid"):
        _run(tmp_path, maps=("ok:1#big",), trials=1)
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["maps"]["ok-1"]["spec"] == "ok:1#alias" and run["maps"]["ok-1"]["shape"] == [8, 10]
    assert run["seed"] == 7 and run["env_config"]["max_decisions"] == 20
    (tmp_path / "episodes.csv").write_text("a,b,c\n1,2,3\n")
    with pytest.raises(EvaluationError, match="not an episodes file"):
        _run(tmp_path, trials=1)


def _write_csv(path, rows):
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow(format_row(r))


def test_summary_numbers_on_hand_made_csv(tmp_path):
    base = {c: None for c in COLUMNS}
    rows = []
    for t, (path, ok) in enumerate([(10.0, True), (12.0, True), (14.0, True), (None, False)]):
        rows.append(
            {
                **base,
                "map": "A",
                "policy": "greedy",
                "trial": t,
                "seed": 0,
                "success": ok,
                "path_length_m": path,
                "explored_ratio": 0.96 if ok else 0.5,
                "decisions": 10,
                "wall_s": 2.0,
            }
        )
    rows.append(
        {
            **base,
            "map": "A",
            "policy": "cost",
            "trial": 0,
            "seed": 0,
            "success": True,
            "path_length_m": 7.5,
            "explored_ratio": 0.97,
            "decisions": 4,
            "wall_s": 1.0,
        }
    )
    rows.append(
        {
            **base,
            "map": "B",
            "policy": "greedy",
            "trial": 0,
            "seed": 0,
            "success": False,
            "explored_ratio": 0.2,
            "decisions": 1,
            "wall_s": 1.0,
            "error": "ValueError: x",
        }
    )
    _write_csv(tmp_path / "episodes.csv", rows)
    s = {(x.map, x.policy): x for x in summarize(tmp_path)}
    g = s[("A", "greedy")]
    assert (g.n, g.n_success, g.n_error, g.success_rate) == (4, 3, 0, 0.75)
    assert (g.mean_path_m, g.min_path_m, g.max_path_m) == (12.0, 10.0, 14.0)
    assert g.var_path_m == pytest.approx(4.0) and g.std_path_m == pytest.approx(2.0)
    assert g.mean_explored_ratio == pytest.approx((3 * 0.96 + 0.5) / 4)
    c = s[("A", "cost")]
    assert c.mean_path_m == 7.5 and c.std_path_m is None and c.var_path_m is None
    b = s[("B", "greedy")]
    assert b.n_error == 1 and b.success_rate == 0 and b.mean_path_m is None
    table = list(csv.DictReader(open(tmp_path / "summary.csv")))
    assert [(r["map"], r["policy"]) for r in table] == [("A", "greedy"), ("A", "cost"), ("B", "greedy")]
    assert table[0]["var_path_m"] == "4.000000" and table[0]["success_rate"] == "0.750000"
    assert table[1]["std_path_m"] == ""
    md = (tmp_path / "summary.md").read_text()
    assert "| A | greedy | 4 | 3/4 | 12.00 | 10.00 | 14.00 | 2.00 | 4.00 |" in md
    assert "1 errors" in md
    assert summarize_rows([]) == []


def test_across_maps_by_hand():
    from frontier4d.evaluation.summary import across_maps, across_maps_markdown

    def row(m, p, ok, path):
        return {
            "map": m,
            "policy": p,
            "success": "1" if ok else "0",
            "path_length_m": str(path) if ok else "",
            "explored_ratio": "0.95",
            "decisions": "3",
            "wall_s": "1",
            "error": "",
        }

    rows = [
        row("A", "greedy", True, 10),
        row("A", "greedy", True, 12),  # mean 11
        row("A", "dgcnn", True, 9.9),  # lower on A: ratio 0.9
        row("B", "greedy", True, 20),
        row("B", "dgcnn", True, 30),  # ratio 1.5
        row("C", "greedy", True, 5),
        row("C", "dgcnn", False, 0),  # no mean on C: no ratio there
    ]
    acc = {r.policy: r for r in across_maps(summarize_rows(rows))}
    d, g = acc["dgcnn"], acc["greedy"]
    assert (d.n_maps, d.n, d.n_success) == (3, 3, 2)
    assert d.ratio_to_reference == pytest.approx((0.9 + 1.5) / 2) and d.n_ratio_maps == 2
    assert d.mean_of_map_means_m == pytest.approx((9.9 + 30) / 2)
    assert (d.lowest_mean_maps, g.lowest_mean_maps) == (1, 2)
    assert g.ratio_to_reference == 1.0 and g.n_ratio_maps == 3
    md = across_maps_markdown(list(acc.values()))
    assert "| dgcnn | 3 | 2/3 | 19.95 | 1.200 (2) | 1 maps |" in md


def test_figures_written(tmp_path):
    out = _run(tmp_path, maps=("ok:1", "dead:1"), trials=2, trace_trials=1)
    assert trace_path(out, "ok-1", "first", 0).exists() and not trace_path(out, "ok-1", "first", 1).exists()
    files = make_figures(out)
    names = sorted(f.name for f in files)
    assert names == [
        "explored_ratio_dead-1.png",
        "explored_ratio_ok-1.png",
        "path_length_boxplot.png",
        "trajectories_dead-1.png",
        "trajectories_ok-1.png",
    ]
    for f in files:
        assert f.stat().st_size > 5000 and f.read_bytes()[:4] == b"\x89PNG"


def test_missing_results_folder_is_clear_error(tmp_path):
    with pytest.raises(EvaluationError, match="no episodes"):
        summarize(tmp_path)
    with pytest.raises(EvaluationError, match="no episodes"):
        make_figures(tmp_path)


def test_in_process_episodes_use_one_torch_thread():
    import torch

    from frontier4d.evaluation.workers import one_torch_thread

    prev = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        with one_torch_thread():
            assert torch.get_num_threads() == 1
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(prev)


def test_script_without_main_guard_is_told_what_to_change(tmp_path):
    # spawned workers import the main script; one that calls evaluate(workers=2) at its top level would
    # have every worker start the evaluation again: each worker refuses, naming the guard
    script = tmp_path / "no_guard.py"
    out = tmp_path / "out"
    script.write_text(
        "from frontier4d.evaluation import evaluate\n"
        f"evaluate(['generated:1:small'], 'greedy', trials=2, seed=0, workers=2, out_dir={str(out)!r},"
        " progress=False)\n"
    )
    res = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert res.returncode != 0
    assert "evaluate() was called while a worker process was importing your script" in res.stderr
    assert 'if __name__ == "__main__":' in res.stderr
    assert "a worker process died (out of memory, or see its error above)" in res.stderr
