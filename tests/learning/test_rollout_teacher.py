"""The rollout teacher over stour: its candidates, its guarantee (never longer than stour from the same
start), the carried base total, and the collection job's resume after a kill."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from frontier4d.config import EnvConfig
from frontier4d.env import ExploreEnv
from frontier4d.errors import ConfigError, Frontier4DError
from frontier4d.learning.dagger import Dataset
from frontier4d.learning.rollout_data import departures, merge_datasets, summarize, teacher_picks
from frontier4d.learning.rollout_teacher import (
    RolloutConfig,
    RolloutTeacher,
    base_episode,
    base_policy,
    candidate_rows,
    collect,
    env_copy,
    finish_with_base,
    teacher_episode,
    tour_to_go,
)

MAPS = ["generated:2:64x80", "generated:3:80x90"]
SRC = Path(__file__).resolve().parents[2] / "src"


def _env(spec: str = MAPS[1]) -> ExploreEnv:
    return ExploreEnv(maps=[spec], config=EnvConfig())


def test_candidates_start_with_stours_choice_and_are_distinct() -> None:
    env = _env()
    obs, _ = env.reset(seed=4)
    pol = base_policy()
    pol.reset(env)
    rows = candidate_rows(env, obs, base_policy(), 3)
    assert rows[0] == pol.act(obs)
    assert len(set(rows)) == len(rows) and 1 <= len(rows) <= 3
    assert candidate_rows(env, obs, base_policy(), 1) == rows[:1]


def test_a_copy_steps_as_the_env_does() -> None:
    env = _env()
    obs, _ = env.reset(seed=5)
    twin = env_copy(env)
    assert twin.unwrapped.occ_map is env.unwrapped.occ_map  # shared, not copied
    a = candidate_rows(env, obs, base_policy(), 1)[0]
    o1, *_ = env.step(a)
    o2, *_ = twin.step(a)
    assert np.array_equal(o1["points"], o2["points"])
    assert env.unwrapped.sim.path_length_m == twin.unwrapped.sim.path_length_m


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_teacher_is_never_longer_than_stour_and_carries_the_base_total_exactly(seed: int) -> None:
    env = _env(MAPS[seed % 2])
    base_m = base_episode(env, seed)
    carried = teacher_episode(env, seed, RolloutTeacher(RolloutConfig(k=3)))
    rolled = teacher_episode(env, seed, RolloutTeacher(RolloutConfig(k=3, reuse_base=False)))
    assert base_m is not None and carried.path_at_goal_m is not None
    assert carried.path_at_goal_m <= base_m + 1e-9
    assert carried.first_base_m == pytest.approx(base_m, abs=1e-9)  # the base's rollout is its episode
    # rolling the base candidate again gives the total carried over: the same decisions and path
    assert rolled.path_at_goal_m == carried.path_at_goal_m
    for a, b in zip(carried.totals_m, rolled.totals_m, strict=True):
        finite = np.isfinite(a) & np.isfinite(b)
        assert np.array_equal(a[finite], b[finite])
    best = [float(np.min(t[np.isfinite(t)])) for t in carried.totals_m if np.isfinite(t).any()]
    assert all(y <= x + 1e-9 for x, y in zip(best, best[1:], strict=False))  # the prediction only improves
    assert best[-1] == pytest.approx(carried.path_at_goal_m, abs=1e-9)


def test_one_candidate_is_the_base_policy() -> None:
    env = _env()
    got = teacher_episode(env, 3, RolloutTeacher(RolloutConfig(k=1)))
    assert got.rollouts == 0
    assert got.path_at_goal_m == base_episode(env, 3)


def test_a_rollout_longer_than_the_episode_is_the_untruncated_one() -> None:
    env = _env()
    whole = teacher_episode(env, 2, RolloutTeacher(RolloutConfig(k=3, reuse_base=False)))
    long = teacher_episode(env, 2, RolloutTeacher(RolloutConfig(k=3, reuse_base=False, horizon=10_000)))
    assert long.path_at_goal_m == whole.path_at_goal_m
    for a, b in zip(whole.totals_m, long.totals_m, strict=True):
        assert np.array_equal(a, b)


def test_a_truncated_rollout_adds_the_tours_cost_to_go() -> None:
    env = _env()
    obs, _ = env.reset(seed=1)
    base = base_policy()
    for _ in range(3):  # a few decisions in, with frontier left
        base.reset(env)
        obs, *_ = env.step(base.act(obs))
    driven, to_go = env.unwrapped.sim.path_length_m, tour_to_go(env, base)
    assert 0.0 < to_go < math.inf
    assert finish_with_base(env_copy(env), obs, base, math.inf, decisions=0) == driven + to_go
    assert (
        finish_with_base(env_copy(env), obs, base, driven + to_go - 1e-6, decisions=0) == math.inf
    )  # pruned
    one = env_copy(env)
    after = finish_with_base(one, obs, base, math.inf, decisions=1)
    assert after == one.unwrapped.sim.path_length_m + tour_to_go(one, base) and after > driven
    got = teacher_episode(env, 1, RolloutTeacher(RolloutConfig(k=3, reuse_base=False, horizon=4)))
    assert got.path_at_goal_m is not None and got.rollouts > 0


def test_the_gate_keeps_only_near_best_candidates() -> None:
    env = _env()
    obs, _ = env.reset(seed=4)
    every = candidate_rows(env, obs, base_policy(), 5)
    assert candidate_rows(env, obs, base_policy(), 5, gate=1e9) == every
    tight = candidate_rows(env, obs, base_policy(), 5, gate=0.0)
    assert tight[0] == every[0] and set(tight) <= set(every) and len(tight) < len(every)
    gated = teacher_episode(env, 4, RolloutTeacher(RolloutConfig(k=3, gate=0.0)))
    assert gated.path_at_goal_m is not None
    assert gated.rollouts < teacher_episode(env, 4, RolloutTeacher(RolloutConfig(k=3))).rollouts


@pytest.mark.parametrize(
    "cfg, word",
    [
        (RolloutConfig(k=0), "k"),
        (RolloutConfig(k=True), "k"),
        (RolloutConfig(prune=1), "prune"),
        (RolloutConfig(reuse_base=False, horizon=-1), "horizon"),
        (RolloutConfig(horizon=5), "reuse_base"),
        (RolloutConfig(gate=-0.1), "gate"),
        (RolloutConfig(gate=math.inf), "gate"),
        (RolloutConfig(gate=True), "gate"),
    ],
)
def test_bad_config_is_one_clear_error(cfg: RolloutConfig, word: str) -> None:
    with pytest.raises(ConfigError, match=f"RolloutConfig.{word}"):
        RolloutTeacher(cfg)


def test_collect_rejects_bad_episodes_and_other_settings_on_resume(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="--episodes"):
        collect(tmp_path / "a", MAPS, 0)
    with pytest.raises(Frontier4DError, match="no-such-map.png"):
        collect(tmp_path / "m", [MAPS[0], str(tmp_path / "no-such-map.png")], 1, log=lambda s: None)
    assert not (tmp_path / "m").exists()  # refused before the folder is made
    with pytest.raises(ConfigError, match="no collected episode"):
        summarize(tmp_path)
    collect(tmp_path / "b", MAPS[:1], 1, seed=1, log=lambda s: None)
    with pytest.raises(ConfigError, match="seed: 1 then, 2 now"):
        collect(tmp_path / "b", MAPS[:1], 2, seed=2, log=lambda s: None)


def _same_files(a: Path, b: Path) -> None:
    assert (a / "episodes.csv").read_bytes() == (b / "episodes.csv").read_bytes()
    names = sorted(p.name for p in (a / "episodes").iterdir())
    assert names == sorted(p.name for p in (b / "episodes").iterdir())
    for name in names:  # the .npz bytes carry zip time stamps: compare the arrays
        with np.load(a / "episodes" / name) as x, np.load(b / "episodes" / name) as y:
            assert sorted(x.files) == sorted(y.files)
            for k in x.files:
                assert np.array_equal(x[k], y[k]), (name, k)


def test_resume_after_a_torn_row_gives_the_same_files(tmp_path: Path) -> None:
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    collect(whole, MAPS, 3, seed=7, log=lambda s: None)
    collect(cut, MAPS, 1, seed=7, log=lambda s: None)
    # a kill while writing episode 1: its files written (the same as the whole run's), half its row
    for name in ("00001.npz", "00001_rollouts.npz"):
        (cut / "episodes" / name).write_bytes((whole / "episodes" / name).read_bytes())
    with open(cut / "episodes.csv", "a") as f:
        f.write("1,20354")
    collect(cut, MAPS, 3, seed=7, log=lambda s: None)
    _same_files(whole, cut)
    got = summarize(cut)
    assert got["episodes"] == 3 and 0 < got["mean_ratio"] <= 1.0
    assert 0 <= got["departure_fraction"] <= 1 and (got["mean_ratio"] < 1) == (got["departure_fraction"] > 0)
    n = merge_datasets(cut, tmp_path / "dataset.npz")
    ds = Dataset.load(tmp_path / "dataset.npz")
    assert n == len(ds) > 0
    assert all(0 <= lab < nf for lab, nf in zip(ds.labels, ds.n_frontier, strict=True))
    two = merge_datasets([cut, whole], tmp_path / "two.npz")  # several collections, in order
    both = Dataset.load(tmp_path / "two.npz")
    assert two == 2 * n and all(np.array_equal(a, b) for a, b in zip(both.points[n:], ds.points, strict=True))
    with pytest.raises(ConfigError, match="no collected episode"):
        merge_datasets([cut, tmp_path / "nothing"], tmp_path / "bad.npz")
    dep = sum(departures(cut / "episodes" / f"{e:05d}_rollouts.npz")[0] for e in range(3))
    assert dep > 0 and merge_datasets(cut, tmp_path / "up.npz", departures_times=3) == n + 2 * dep
    with pytest.raises(ConfigError, match="departures_times"):
        merge_datasets(cut, tmp_path / "bad.npz", departures_times=0)
    with pytest.raises(ConfigError, match="does not exist"):
        merge_datasets(cut, tmp_path / "no" / "such" / "dataset.npz")
    # soft labels from the rollout totals: the winner most likely, every rolled candidate choosable
    assert merge_datasets(cut, tmp_path / "soft.npz", soft_tau_m=2.0) == n
    soft = Dataset.load(tmp_path / "soft.npz")
    picks = [p for e in range(3) for p in teacher_picks(cut / "episodes" / f"{e:05d}_rollouts.npz")]
    spread = 0
    for (rows, p), lab, ok in zip(soft.soft, soft.labels, soft.allowed, strict=True):
        assert p.sum() == pytest.approx(1.0) and ok[rows].all()
        assert p[rows == lab].sum() == pytest.approx(p.max())  # the teacher's pick: a shortest total
        spread += len(rows) > 1
    assert spread > 0 and len(picks) == n
    with pytest.raises(ConfigError, match="soft_tau_m"):
        merge_datasets(cut, tmp_path / "bad.npz", soft_tau_m=-1.0)


@pytest.mark.slow
def test_kill_9_mid_run_and_resume_gives_the_same_files(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "frontier4d.learning.rollout_teacher", "collect", "--maps", *MAPS]
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    args = ["--episodes", "5", "--seed", "3"]
    subprocess.run([*cmd, "--out", str(whole), *args], env=env, check=True, capture_output=True)
    proc = subprocess.Popen([*cmd, "--out", str(cut), *args], env=env, stdout=subprocess.DEVNULL)
    rows = cut / "episodes.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # kill after the second episode's row, mid-way through the third
        if rows.is_file() and len(rows.read_text().splitlines()) >= 3:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert len(rows.read_text().splitlines()) < 6  # it was stopped before the end
    subprocess.run([*cmd, "--out", str(cut), *args], env=env, check=True, capture_output=True)
    _same_files(whole, cut)
    assert not math.isnan(summarize(cut)["mean_ratio"])
