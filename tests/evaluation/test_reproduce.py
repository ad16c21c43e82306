"""``frontier4d reproduce``: the quick run on generated maps (every step, resumable), policy discovery,
the map sets of the data folder, one clear error without it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from frontier4d.errors import ConfigError, MapError
from frontier4d.evaluation.oracle import ORACLE_CSV, read_oracle
from frontier4d.evaluation.records import read_episodes
from frontier4d.evaluation.reproduce import (
    HOUSEEXPO4,
    KTH_ENV_LIMITS,
    MapSets,
    Plan,
    available_policies_for_results,
    default_map_sets,
    reproduce,
)

SUBFOLDERS = (
    "houseexpo4",
    "houseexpo_test37",
    "scalability_maps",
    "scalability_kth",
    "dungeon_test",
    "oracle_houseexpo4",
    "oracle_houseexpo_test37",
    "oracle_scalability_maps",
    "oracle_scalability_kth",
    "oracle_dungeon_test",
    "scalability_timing",
)


def test_quick_reproduce_on_generated_maps_and_resume(tmp_path):
    sets = MapSets(
        houseexpo4=("generated:1:small",),
        test37=("generated:2:small",),
        scalability=("generated:3:small",),
        kth=("generated:4:small",),
        dungeon=("generated:5:small",),
    )
    plan = Plan(1, 1, 1, 1, (64,), 1, 1, trials_dungeon=1)
    rep = reproduce(tmp_path, quick=True, map_sets=sets, policies=["greedy"], plan=plan, progress=False)
    assert [s["step"] for s in rep.steps] == list(SUBFOLDERS)
    for name in SUBFOLDERS:
        assert (tmp_path / name).is_dir()
    eps = read_episodes(tmp_path / "houseexpo4" / "episodes.csv")
    orc = read_oracle(tmp_path / "oracle_houseexpo4" / ORACLE_CSV)
    assert [(e["map"], e["trial"], e["start_x_m"]) for e in eps] == [
        (o["map"], o["trial"], o["start_x_m"]) for o in orc
    ]
    assert (tmp_path / "oracle_houseexpo4" / "oracle_ratio.md").exists()
    assert (tmp_path / "houseexpo4" / "summary.md").exists()
    assert (tmp_path / "houseexpo4" / "figures" / "path_length_boxplot.png").exists()
    assert json.loads((tmp_path / "reproduce.json").read_text())["quick"] is True
    kth_run = json.loads((tmp_path / "scalability_kth" / "run.json").read_text())
    assert kth_run["env_config"]["max_decisions"] == KTH_ENV_LIMITS["max_decisions"]
    assert kth_run["env_config"]["max_points"] == KTH_ENV_LIMITS["max_points"]
    snapshot = {p: p.read_bytes() for p in tmp_path.rglob("*.csv")}
    reproduce(tmp_path, quick=True, map_sets=sets, policies=["greedy"], plan=plan, progress=False)
    changed = [
        p
        for p, b in snapshot.items()
        if p.read_bytes() != b and p.name not in ("summary.csv", "oracle_ratio.csv")
    ]
    assert changed == []  # nothing re-run: every step resumed from its files


def test_learned_policies_without_weights_are_skipped_with_a_reason():
    from frontier4d.policies import dgcnn

    run, skipped = available_policies_for_results()
    assert run[-7:] == ["greedy", "tour", "dtour", "ctour", "stour", "cost", "random"]
    assert not set(run) & set(skipped)
    assert "ptour" not in run and "true map" in skipped["ptour"]  # privileged: never in the comparison
    if dgcnn.SHIPPED_WEIGHTS.is_file():
        assert run[0] == "dgcnn" or "dgcnn" in run
    else:
        assert "dgcnn" not in run and "shipped" in skipped["dgcnn"]


def test_missing_data_folder_is_one_clear_error(tmp_path):
    with pytest.raises(MapError, match="FRONTIER4D_DATA"):
        default_map_sets(tmp_path / "nowhere")
    with pytest.raises(MapError, match="lacks"):
        default_map_sets(tmp_path)


def test_default_map_sets_from_the_data_folder(data_dir: Path):
    sets = default_map_sets(data_dir)
    assert [Path(s).stem for s in sets.houseexpo4] == list(HOUSEEXPO4)
    assert len(sets.test37) == 37 and all(Path(s).exists() for s in sets.test37)
    assert set(sets.houseexpo4) <= set(sets.test37)
    assert len(sets.scalability) == 2 and len(sets.kth) == 3 and len(sets.dungeon) == 20


def test_cli_without_data_fails_in_one_line(tmp_path, monkeypatch, capsys):
    from frontier4d.cli import main

    monkeypatch.setattr("frontier4d.evaluation.reproduce.data_dir", lambda: None)
    assert main(["reproduce", "--out", str(tmp_path), "--quick", "--no-progress"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "map data folder" in err[0]


def test_the_quick_plan_is_one_map_one_trial_short_episodes():
    from frontier4d.evaluation.reproduce import quick_plan

    plan = quick_plan()
    assert plan.maps_per_step == 1 and plan.max_decisions is not None and plan.max_decisions <= 50
    trials = (plan.trials_houseexpo4, plan.trials_test37, plan.trials_scalability, plan.trials_kth)
    assert max(trials) == 1 and plan.trials_dungeon == 1


def test_quick_caps_every_step_but_keeps_each_one(tmp_path):
    sets = MapSets(
        houseexpo4=("generated:1:small", "generated:6:small"),
        test37=("generated:2:small", "generated:7:small"),
        scalability=("generated:3:small",),
        kth=("generated:4:small",),
        dungeon=("generated:5:small",),
    )
    plan = Plan(1, 1, 1, 1, (64,), 1, 1, trials_dungeon=1, maps_per_step=1, max_decisions=3)
    rep = reproduce(tmp_path, quick=True, map_sets=sets, policies=["greedy"], plan=plan, progress=False)
    assert [s["step"] for s in rep.steps] == list(SUBFOLDERS)
    for name in ("houseexpo4", "houseexpo_test37", "scalability_kth"):
        eps = read_episodes(tmp_path / name / "episodes.csv")
        assert len({e["map"] for e in eps}) == 1 and all(int(e["decisions"]) <= 3 for e in eps)
        run = json.loads((tmp_path / name / "run.json").read_text())
        assert run["env_config"]["max_decisions"] == 3
    kth_run = json.loads((tmp_path / "scalability_kth" / "run.json").read_text())
    assert kth_run["env_config"]["max_points"] == KTH_ENV_LIMITS["max_points"]


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_reproduce_quick_on_the_data_takes_at_most_five_minutes(tmp_path, data_dir):
    """The issue's check: ``frontier4d reproduce --quick`` on the real map sets, every step, <= 5 minutes
    on a 2-core machine (a new process, as a user runs it)."""
    import os
    import subprocess
    import sys
    import time

    env = {**os.environ, "FRONTIER4D_DATA": str(data_dir)}
    cmd = [sys.executable, "-m", "frontier4d.cli", "reproduce", "--out", str(tmp_path / "q"), "--quick"]
    t0 = time.perf_counter()
    done = subprocess.run(cmd + ["--no-progress"], env=env, capture_output=True, text=True, timeout=900)
    wall = time.perf_counter() - t0
    assert done.returncode == 0, done.stderr[-2000:]
    steps = [s["step"] for s in json.loads((tmp_path / "q" / "reproduce.json").read_text())["steps"]]
    assert "real_buildings/paper_2m_180" in steps and "oracle_real_buildings/paper_2m_180" in steps
    core = [s for s in steps if "real_buildings" not in s]  # the real-buildings step: its first sensor
    assert core[: len(SUBFOLDERS) - 1] == list(SUBFOLDERS[:-1]) and core[-1] == "scalability_timing"
    assert wall <= 300, f"reproduce --quick took {wall:.0f} s"


def test_real_buildings_step_runs_each_sensor_with_the_real_map_settings(tmp_path):
    sets = MapSets(houseexpo4=(), test37=(), scalability=(), real=("slamlike:1:generated:1:small",))
    plan = Plan(1, 1, 1, 1, (64,), 1, 1, trials_dungeon=1, max_decisions=3, trials_real=1)
    rep = reproduce(tmp_path, map_sets=sets, policies=["greedy"], plan=plan, progress=False)
    names = [s["step"] for s in rep.steps]
    sensors = ["paper_2m_180", "lidar_3.5m_360", "lidar_8m_360"]
    assert [n for n in names if n.startswith("real_buildings/")] == [f"real_buildings/{s}" for s in sensors]
    assert [n for n in names if n.startswith("oracle_real")] == [
        f"oracle_real_buildings/{s}" for s in sensors
    ]
    run = json.loads((tmp_path / "real_buildings" / "lidar_8m_360" / "run.json").read_text())
    sim = run["env_config"]["sim"]
    assert (sim["laser_fov_deg"], sim["laser_range_m"], sim["explorable"]) == (360.0, 8.0, "nearby")
    assert run["env_config"]["state"]["sliver_max_cells"] > 0
    assert (
        "nearby observable free cells"
        in (tmp_path / "real_buildings" / "paper_2m_180" / "summary.md").read_text()
    )


def test_steps_runs_only_the_named_steps_and_refuses_unknown_ones(tmp_path):
    sets = MapSets(houseexpo4=("generated:1:small",), test37=(), scalability=(), real=("generated:2:small",))
    plan = Plan(1, 1, 1, 1, (64,), 1, 1, trials_dungeon=1, max_decisions=3, trials_real=1)
    rep = reproduce(
        tmp_path, map_sets=sets, policies=["greedy"], plan=plan, progress=False, steps=["real_buildings"]
    )
    names = [s["step"] for s in rep.steps]
    assert names and all("real_buildings/" in n for n in names)
    assert not (tmp_path / "houseexpo4").exists() and not (tmp_path / "scalability_timing").exists()
    with pytest.raises(ConfigError, match="unknown reproduce step 'houseexpo'"):
        reproduce(
            tmp_path, map_sets=sets, policies=["greedy"], plan=plan, progress=False, steps=["houseexpo"]
        )
