"""The team evaluation: the same starts for every policy and size, resumable, a paired summary; the CLI."""

from __future__ import annotations

import csv
import json

import pytest
import torch

from frontier4d.config import EnvConfig
from frontier4d.errors import ConfigError
from frontier4d.evaluation.records import EvaluationError
from frontier4d.evaluation.reproduce import COMMITTED_RULES
from frontier4d.policies.classic import GreedyPolicy
from frontier4d.policies.registry import register_policy
from frontier4d.team.evaluate import (
    TEAM_COLUMNS,
    TEAM_RUN_JSON,
    evaluate_team,
    read_team_record,
    robots_list,
    team_summary,
)


def test_team_evaluation_rows_starts_resume_and_summary(tmp_path, two_rooms):
    out = tmp_path / "run"
    cfg = EnvConfig(max_points=2048)
    evaluate_team(
        [two_rooms], ["greedy", "coord_greedy"], "1,2", 1, 0, out_dir=out, env_config=cfg, progress=False
    )
    rows = list(csv.DictReader(open(out / "episodes.csv")))
    assert len(rows) == 4 and tuple(rows[0]) == TEAM_COLUMNS
    assert len({(r["start_x_m"], r["start_y_m"]) for r in rows}) == 1  # robot 0 starts alike everywhere
    assert all(r["success"] == "1" and r["contacts"] == "0" for r in rows)
    single = {r["policy"]: r for r in rows if r["robots"] == "1"}
    assert single["greedy"]["makespan_m"] == single["coord_greedy"]["makespan_m"]  # one robot: no teammate
    evaluate_team(
        [two_rooms], ["greedy", "coord_greedy"], "1,2", 1, 0, out_dir=out, env_config=cfg, progress=False
    )
    assert len(list(csv.DictReader(open(out / "episodes.csv")))) == 4  # resumed: nothing run twice
    summary = {(s["policy"], s["robots"]): s for s in team_summary(rows, reference="greedy")}
    two = summary[("greedy", 2)]
    m1, m2 = (
        float(r["makespan_m"]) for r in sorted(rows, key=lambda r: r["robots"]) if r["policy"] == "greedy"
    )
    assert two["speedup"] == pytest.approx(m1 / m2) and two["vs_ref"] == pytest.approx(m2 / m1)
    assert (out / "team_summary.md").read_text().count("\n") == 6
    with pytest.raises(EvaluationError, match="other settings \\(seed: 0 then, 5 now\\)"):
        evaluate_team([two_rooms], ["greedy"], 1, 1, 5, out_dir=out, env_config=cfg, progress=False)


def test_bad_team_sizes_and_policies_are_one_error(tmp_path, two_rooms):
    assert robots_list("3,1,3") == [1, 3]
    for bad in ("0", "9", "two", []):
        with pytest.raises(ConfigError, match="--robots"):
            robots_list(bad)
    with pytest.raises(ConfigError):
        evaluate_team([two_rooms], ["nonsense"], 1, 1, 0, out_dir=tmp_path / "x", progress=False)


def test_cli_a_removed_team_tour_option_is_one_error(tmp_path, capsys):
    from frontier4d.cli import main

    out = tmp_path / "run"
    argv = ["evaluate", "--robots", "2", "--maps", "generated:1:small", "--policies", "yield_tour"]
    assert main([*argv, "--option", "yield_tour.voronoi=true", "--out", str(out), "--no-progress"]) == 1
    assert "policy yield_tour: the option 'voronoi' was removed" in capsys.readouterr().err
    assert not out.exists()  # refused before any work


def test_cli_evaluate_and_demo_robots(tmp_path):
    from frontier4d.cli import main

    out = tmp_path / "ev"
    assert (
        main(
            [
                "evaluate",
                "--robots",
                "1,2",
                "--maps",
                "generated:1:small",
                "--policies",
                "greedy",
                "--trials",
                "1",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    assert len(list(csv.DictReader(open(out / "episodes.csv")))) == 2
    demo = tmp_path / "demo"
    assert (
        main(
            [
                "demo",
                "--robots",
                "2",
                "--map",
                "generated:1:small",
                "--policy",
                "coord_greedy",
                "--gif",
                "--out",
                str(demo),
            ]
        )
        == 0
    )
    assert (demo / "team.png").is_file() and (demo / "team.gif").is_file()


def test_a_team_record_of_format_1_resumes_with_the_group_rule_it_ran_with(tmp_path, two_rooms):
    """team_run.json without ``format`` was written while the team env blacklisted whole groups for good,
    whatever its env_config said: it resumes with that rule and is refused with the new default."""
    out = tmp_path / "run"
    old_rule = EnvConfig(max_points=2048, **COMMITTED_RULES)
    evaluate_team([two_rooms], ["greedy"], 1, 1, 0, out_dir=out, env_config=old_rule, progress=False)
    rec = json.loads((out / TEAM_RUN_JSON).read_text())
    assert rec["format"] == 2 and rec["env_config"]["blacklist_radius_m"] is None
    del rec["format"]  # as written before: the env_config recorded the unread defaults
    rec["env_config"].update(blacklist_radius_m=0.3, blacklist_retry=True, blacklist_block_m=0.15)
    (out / TEAM_RUN_JSON).write_text(json.dumps(rec))
    assert read_team_record(out / TEAM_RUN_JSON)["env_config"]["blacklist_retry"] is False
    with pytest.raises(EvaluationError, match="other settings \\(env_config.blacklist_"):
        evaluate_team(
            [two_rooms],
            ["greedy"],
            1,
            2,
            0,
            out_dir=out,
            env_config=EnvConfig(max_points=2048),
            progress=False,
        )
    evaluate_team([two_rooms], ["greedy"], 1, 2, 0, out_dir=out, env_config=old_rule, progress=False)
    assert len(list(csv.DictReader(open(out / "episodes.csv")))) == 2  # resumed
    rec = json.loads((out / TEAM_RUN_JSON).read_text())
    assert rec["format"] == 2 and rec["env_config"]["blacklist_radius_m"] is None  # the record now says it
    (out / TEAM_RUN_JSON).write_text("[1]")
    with pytest.raises(EvaluationError, match="unreadable"):
        read_team_record(out / TEAM_RUN_JSON)


def test_cli_comm_range(tmp_path, capsys):
    from frontier4d.cli import main

    demo = tmp_path / "demo"
    argv = ["demo", "--robots", "2", "--map", "generated:1:small", "--policy", "greedy", "--out", str(demo)]
    assert main([*argv, "--comm-range-m", "3"]) == 0
    assert json.loads((demo / "team_episode.json").read_text())["team_config"]["comm_range_m"] == 3.0
    capsys.readouterr()
    assert main([*argv, "--comm-range-m", "0"]) == 1
    assert "--comm-range-m must be a number of metres > 0" in capsys.readouterr().err
    assert main(["demo", "--map", "generated:1:small", "--comm-range-m", "3", "--out", str(demo)]) == 1
    assert "--comm-range-m needs --robots" in capsys.readouterr().err
    ev = ["evaluate", "--maps", "generated:1:small", "--policies", "greedy", "--trials", "1", "--no-progress"]
    assert main([*ev, "--comm-range-m", "3", "--out", str(tmp_path / "x")]) == 1
    assert "--comm-range-m needs --robots" in capsys.readouterr().err


class _ThreadProbe(GreedyPolicy):
    """Greedy, noting torch's intra-op thread count at every decision."""

    name = "thread_probe_test"
    seen: list[int] = []

    def act(self, obs):
        self.seen.append(torch.get_num_threads())
        return super().act(obs)


def test_team_episodes_and_the_team_bench_run_one_torch_thread(tmp_path, two_rooms):
    """A learned policy's batch-1 forward gains nothing from more threads and on a loaded machine loses
    several-fold: the serial team evaluation and the team bench run one, as the evaluation's workers do,
    and give the caller's setting back."""
    from frontier4d.team.bench import bench_team_decision

    register_policy(_ThreadProbe.name)(_ThreadProbe)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        evaluate_team([two_rooms], [_ThreadProbe.name], 2, 1, 0, out_dir=tmp_path / "run", progress=False)
        assert _ThreadProbe.seen and set(_ThreadProbe.seen) == {1}
        assert torch.get_num_threads() == 2
        _ThreadProbe.seen.clear()
        bench_team_decision("generated:1:small", robots=2, policy=_ThreadProbe.name, decisions=3)
        assert set(_ThreadProbe.seen) == {1} and len(_ThreadProbe.seen) == 4  # the warm-up decision too
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
