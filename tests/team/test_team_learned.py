"""The learned team policy ``team_dgcnn`` and its DAgger: a team of one is ``dgcnn`` bit for bit, the
teammates enter the cloud as points of types 2 and 3, a run folder resumes as if never stopped, and bad
inputs give one clear error."""

from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np
import pytest

from frontier4d.config import EnvConfig
from frontier4d.errors import CheckpointError, ConfigError
from frontier4d.evaluation.records import EvaluationError
from frontier4d.learning.team_imitate import (
    TeamImitateConfig,
    committed_iterations,
    main,
    roll_team_episode,
    team_imitate,
)
from frontier4d.nets.cloud import CompactCloud
from frontier4d.policies import make_policy
from frontier4d.policies.dgcnn import SHIPPED_WEIGHTS
from frontier4d.team import TeamExploreEnv
from frontier4d.team.compare import compare
from frontier4d.team.compare import main as compare_main
from frontier4d.team.env import TEAMMATE, TEAMMATE_GOAL, WAIT
from frontier4d.team.evaluate import evaluate_team, read_team_episodes, team_option_kwargs
from frontier4d.team.learned import TEAM_POINT_ROW, team_points_of, with_team_points
from frontier4d.team.planners import TEAM_POLICIES, TeamTourPolicy, make_team_policy

MAP = "generated:3"
SMALL = EnvConfig(max_decisions=6)


def _steps(env: TeamExploreEnv, policy, seed: int = 5):
    obs, info = env.reset(seed=seed)
    policy.reset(env)
    while not env.ended:
        yield obs
        obs, _, term, trunc, info = env.step(policy.act(obs))
        if term or trunc:
            return


def test_a_team_of_one_is_dgcnn() -> None:
    env = TeamExploreEnv(maps=[MAP], config=SMALL, robots=1)
    team, single = make_team_policy("team_dgcnn"), make_policy("dgcnn")
    single.reset(env)
    n = 0
    for obs in _steps(env, team):
        cloud, allowed = team.cloud(obs)
        q = np.full(len(obs["valid_mask"]), -np.inf, dtype=np.float32)
        q[cloud.rows[: cloud.n_frontier]] = team.scores(cloud)
        assert not (cloud.rows == TEAM_POINT_ROW).any()
        assert np.array_equal(q, single.q_values(obs))  # bit for bit
        assert np.array_equal(allowed, single.allowed_rows(obs)[cloud.rows[: cloud.n_frontier]])
        assert team.act(obs) == single.act(obs)
        n += 1
    assert n == 6


def test_teammates_are_points_of_types_2_and_3() -> None:
    env = TeamExploreEnv(maps=[MAP], config=SMALL, robots=3)
    policy = make_team_policy("team_dgcnn")
    seen_goal = False
    for obs in _steps(env, policy):
        cloud, _ = policy.cloud(obs)
        team = cloud.rows == TEAM_POINT_ROW
        types = cloud.points[team, 2]
        assert (types == TEAMMATE).sum() == 2  # both teammates, every decision
        seen_goal |= bool((types == TEAMMATE_GOAL).any())
        assert not team[: cloud.n_frontier].any()  # never a frontier row: never chosen
        assert (cloud.points[team, 4:] == 0).all()  # no group or tour value
        assert cloud.graph.shape == (cloud.n_points, policy.net.config.k)
        assert cloud.points[team, 3].min() >= cloud.points[~team, 3].min()  # the anchor stays put
    assert seen_goal
    info = env._info()
    assert info["contacts"] == 0 and info["decisions"] == 18


def test_with_team_points() -> None:
    base = CompactCloud(
        points=np.array([[0, 0, 1, 2.0, 0.5], [1, 0, 0, 1.0, 0]], dtype=np.float32),
        n_frontier=1,
        rows=np.array([0, 3]),
    )
    obs = {
        "team_points": np.array([[5, 5, 2, 0.2], [6, 6, 3, 3.0], [9, 9, 9, 9]], dtype=np.float32),
        "team_mask": np.array([1, 1, 0], dtype=np.int8),
    }
    rows = team_points_of(obs)
    assert rows.shape == (2, 4)
    out = with_team_points(base, rows, 2)
    assert out.n_frontier == 1 and list(out.rows) == [0, 3, TEAM_POINT_ROW, TEAM_POINT_ROW]
    assert np.allclose(out.points[2], [5, 5, 2, 1.0, 0])  # d raised to the cloud's least d
    assert np.allclose(out.points[3], [6, 6, 3, 3.0, 0])
    assert out.graph.shape == (4, 2)
    assert team_points_of({}).shape == (0, 4)
    with pytest.raises(ConfigError, match="team_mask"):
        team_points_of({"team_points": obs["team_points"]})


def test_bad_checkpoint_and_options(tmp_path) -> None:
    with pytest.raises(CheckpointError, match="does not exist"):
        make_team_policy("team_dgcnn", checkpoint=str(tmp_path / "none.safetensors"))
    with pytest.raises(ConfigError, match="team_dgcnn"):
        make_team_policy("team_dgcnn", nonsense=1)
    with pytest.raises(ConfigError, match="reset"):
        make_team_policy("team_dgcnn").cloud({"points": np.zeros((1, 4))})
    assert team_option_kwargs(["team_dgcnn", "stour"], [], ["RUN"]) == {"team_dgcnn": {"checkpoint": "RUN"}}
    with pytest.raises(ConfigError, match="none of team_tour takes"):
        team_option_kwargs(["team_tour"], [], ["RUN"])
    with pytest.raises(ConfigError, match="name the policy"):
        team_option_kwargs(["team_dgcnn", "dgcnn"], [], ["RUN"])
    with pytest.raises(ConfigError, match="takes no checkpoint"):
        team_option_kwargs(["team_dgcnn", "stour"], [], ["stour=RUN"])


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_dagger_run_folder_and_resume(tmp_path) -> None:
    cfg = TeamImitateConfig(
        iterations=2, episodes_per_iter=1, robots=[2], max_decisions=2, epochs=1, batch_size=2
    )
    whole, split = tmp_path / "whole", tmp_path / "split"
    team_imitate(whole, [MAP], None, cfg, seed=3, log=lambda s: None)
    team_imitate(split, [MAP], None, dataclasses.replace(cfg, iterations=1), seed=3, log=lambda s: None)
    (split / "iterations" / "001.tmp").mkdir()  # a half-written iteration is dropped
    team_imitate(split, resume=True, iterations=2, log=lambda s: None)
    assert committed_iterations(whole) == committed_iterations(split) == 2
    assert not (split / "iterations" / "001.tmp").exists()
    assert _digest(whole / "dgcnn.safetensors") == _digest(split / "dgcnn.safetensors")
    recs = [json.loads(line) for line in (whole / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in recs] == [0, 1] and recs[1]["samples"] > recs[0]["samples"] > 0
    record = json.loads((whole / "config.json").read_text())
    assert record["kind"] == "team_imitate" and record["maps"] == [MAP]
    # the run folder is a team_dgcnn checkpoint; a team of one still acts
    policy = make_team_policy("team_dgcnn", checkpoint=str(whole))
    assert policy.checkpoint == whole / "dgcnn.safetensors"
    with pytest.raises(ConfigError, match="already holds a run"):
        team_imitate(whole, [MAP], None, cfg, seed=3, log=lambda s: None)


def test_dagger_bad_args(tmp_path, capsys) -> None:
    for bad, match in (
        ({"robots": [0]}, "robots"),
        ({"robots": []}, "robots"),
        ({"teacher": "greedy"}, "teacher"),
        ({"beta0": 2.0}, "beta0"),
        ({"episodes_per_iter": 0}, "episodes_per_iter"),
        ({"teacher_options": {"nonsense": 1}}, "team_tour"),
        ({"teacher_options": {"mate_fields": True}}, "'mate_fields' was removed"),
    ):
        with pytest.raises(ConfigError, match=match):
            TeamImitateConfig(**bad).validate()
    with pytest.raises(CheckpointError, match="config.json"):
        team_imitate(tmp_path / "empty", resume=True)
    with pytest.raises(CheckpointError, match="does not exist"):
        team_imitate(tmp_path / "run", [MAP], tmp_path / "none.safetensors")
    assert not (tmp_path / "run").exists()
    assert main(["--out", str(tmp_path / "run"), "--maps", MAP, "--robots", "2,x"]) == 2
    assert main(["--out", str(tmp_path / "run"), "--resume", "--robots", "2"]) == 2
    err = capsys.readouterr().err
    assert "--robots takes team sizes" in err and "drop --robots" in err


def test_evaluate_team_dgcnn_beside_a_planner(tmp_path, capsys) -> None:
    """A folder of team_tour results takes team_dgcnn with its checkpoint later (a new policy brings
    its options); the paired comparison reads both."""
    kw = {"maps": [MAP], "robots": [2], "trials": 1, "seed": 0, "out_dir": tmp_path, "progress": False}
    cfg = EnvConfig(max_decisions=3)
    evaluate_team(policies=["team_tour"], env_config=cfg, **kw)
    ckpt = {"team_dgcnn": {"checkpoint": str(SHIPPED_WEIGHTS)}}
    evaluate_team(policies=["team_dgcnn"], env_config=cfg, policy_kwargs=ckpt, **kw)
    rows = read_team_episodes(tmp_path / "episodes.csv")
    assert sorted(r["policy"] for r in rows) == ["team_dgcnn", "team_tour"]
    assert [(r["termination"], r["contacts"]) for r in rows] == [("truncated", "0")] * 2, rows
    with pytest.raises(EvaluationError, match="policy_kwargs.team_tour.k"):
        evaluate_team(policies=["team_tour"], env_config=cfg, policy_kwargs={"team_tour": {"k": 3}}, **kw)
    for r in rows:  # as if both had reached the goal
        r.update(success="1", makespan_m="10" if r["policy"] == "team_tour" else "8")
    (table,) = compare(rows, "team_dgcnn", "team_tour")
    assert (table["pairs"], table["ratio"], table["shorter"]) == (1, 0.8, 1)
    assert compare_main([str(tmp_path), "--policy", "team_dgcnn", "--versus", "greedy"]) == 2
    assert "no episode of policy 'greedy'" in capsys.readouterr().err


def test_a_teachers_wait_labels_nothing(monkeypatch) -> None:
    """A teacher's WAIT (yield_tour's) stores no state; with beta 1 the robot then waits."""

    class EveryOtherWait(TeamTourPolicy):
        calls = 0

        def act(self, obs):
            EveryOtherWait.calls += 1
            return WAIT if EveryOtherWait.calls % 2 else super().act(obs)

    monkeypatch.setitem(TEAM_POLICIES, "team_tour", EveryOtherWait)
    cfg = TeamImitateConfig(robots=[2], max_decisions=3)
    net = make_team_policy("team_dgcnn").net
    ep = roll_team_episode([MAP], cfg.env_config(), net, cfg, 1.0, seed=4)
    assert ep.decisions == 6 and len(ep.labels) == 3  # three waits, three labelled frontiers
    assert all(0 <= lab < nf for lab, nf in zip(ep.labels, ep.n_frontier, strict=True))
