"""The cnn baseline: packed crop replay, network, policy on LocalExplore-v0, harness, training pipeline."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from frontier4d.config import EnvConfig, SimConfig
from frontier4d.env.local import LOCAL_ENV_ID, LocalEnvConfig, LocalExploreEnv
from frontier4d.errors import ActionError, CheckpointError, ConfigError
from frontier4d.evaluation.harness import evaluate
from frontier4d.evaluation.jobs import Backend
from frontier4d.grid import FREE, OCCUPIED
from frontier4d.learning.cnn_learner import (
    CNNLearner,
    CropReplayBuffer,
    pack_codes,
    unpack_codes,
    wander_teacher,
)
from frontier4d.learning.dqn import DQNConfig
from frontier4d.learning.training import train
from frontier4d.maps import OccupancyMap
from frontier4d.nets.cnnnet import CNNConfig, LocalCNN
from frontier4d.nets.weights import save_net_weights
from frontier4d.policies import make_policy

SMALL = CNNConfig(crop_px=40, channels=(4, 8, 8), hidden=16)
LOCAL = LocalEnvConfig(crop_size_m=2.5, max_steps=12)  # 40 px crops, 12-command episodes


def _weights(tmp_path: Path, cfg: CNNConfig = SMALL) -> Path:
    torch.manual_seed(0)
    path = tmp_path / "cnn.safetensors"
    save_net_weights(LocalCNN(cfg), path, "frontier4d-cnn-v1")
    return path


def test_no_shipped_weights_is_a_clear_error(tmp_path: Path, monkeypatch) -> None:
    import frontier4d.policies.cnn as module

    monkeypatch.setattr(module, "SHIPPED_WEIGHTS", tmp_path / "absent.safetensors")
    with pytest.raises(CheckpointError, match="no trained weights of the cnn policy.*--algo cnn"):
        make_policy("cnn")


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 13), st.integers(0, 2**32 - 1))
def test_pack_unpack_roundtrip(side: int, seed: int) -> None:
    crop = np.random.default_rng(seed).integers(0, 3, size=(side, side)).astype(np.uint8)
    packed = pack_codes(crop)
    assert packed.shape == ((side * side + 3) // 4,)
    assert np.array_equal(unpack_codes(packed, side), crop)
    assert np.array_equal(unpack_codes(np.stack([packed, packed]), side), np.stack([crop, crop]))


def test_pack_layout_exact() -> None:
    crop = np.array([[1, 2], [0, 1]], dtype=np.uint8)
    assert pack_codes(crop).tolist() == [1 | (2 << 2) | (0 << 4) | (1 << 6)]


def test_crop_replay_roundtrip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    buf = CropReplayBuffer(4, 6)
    crops = rng.integers(0, 3, size=(6, 6, 6)).astype(np.uint8)
    for i in range(5):  # wraps around: 5 adds into 4 slots
        buf.add(crops[i], i % 3, float(i), crops[i + 1], i == 4, 0.9)
    assert len(buf) == 4 and buf.pos == 1
    buf.save(tmp_path / "r.npz")
    back = CropReplayBuffer.load(tmp_path / "r.npz")
    s1 = buf.sample(8, np.random.default_rng(1))
    s2 = back.sample(8, np.random.default_rng(1))
    for a, b in zip(
        (s1.obs, s1.actions, s1.rewards, s1.next_obs, s1.terminated),
        (s2.obs, s2.actions, s2.rewards, s2.next_obs, s2.terminated),
        strict=True,
    ):
        assert np.array_equal(a, b)
    for o, r, nx in zip(s1.obs, s1.rewards, s1.next_obs, strict=True):  # transitions stay intact
        i = int(r)
        assert np.array_equal(o, crops[i]) and np.array_equal(nx, crops[i + 1])
    with pytest.raises(ConfigError, match="6 x 6"):
        buf.add(crops[0][:5], 0, 0.0, crops[1], False, 0.9)
    with pytest.raises(CheckpointError):
        CropReplayBuffer.load(tmp_path / "missing.npz")


def test_wander_teacher() -> None:
    crop = np.full((64, 64), FREE, dtype=np.uint8)
    assert wander_teacher(crop) == 0
    crop[27, 32] = OCCUPIED  # 0.3 m ahead of the robot: blocked
    assert wander_teacher(crop) == 2
    crop[27, 32] = FREE
    crop[40, 32] = OCCUPIED  # behind the robot: no matter
    assert wander_teacher(crop) == 0


def test_net_shapes_and_errors() -> None:
    net = LocalCNN(SMALL)
    assert net(torch.zeros(2, 40, 40, dtype=torch.uint8)).shape == (2, 3)
    with pytest.raises(ConfigError, match="expects crops"):
        net(torch.zeros(1, 64, 64))
    with pytest.raises(ConfigError, match="crop_px"):
        CNNConfig(crop_px=20).validate()
    assert CNNConfig.from_dict(SMALL.to_dict()) == SMALL


def test_policy_acts_on_local_env(tmp_path: Path, two_rooms: OccupancyMap) -> None:
    pol = make_policy("cnn", checkpoint=str(_weights(tmp_path)), epsilon=0.0)
    assert pol.name == "cnn" and pol.env_id == LOCAL_ENV_ID
    env = LocalExploreEnv(maps=[two_rooms], config=LOCAL)
    obs, _ = env.reset(seed=0)
    pol.reset(env, seed=0)
    for _ in range(5):
        a = pol.act(obs)
        assert a == int(np.argmax(pol.q_values(obs))) and env.action_space.contains(a)
        obs, *_ = env.step(a)
    with pytest.raises(ActionError, match="frontier observation"):
        pol.act({"points": np.zeros((4, 4))})
    with pytest.raises(ActionError, match="40 x 40"):
        pol.act(np.zeros((64, 64), np.uint8))
    # epsilon-greedy commands are reproducible from the policy seed
    pe = make_policy("cnn", checkpoint=str(_weights(tmp_path)), epsilon=0.5)
    runs = []
    for _ in range(2):
        pe.reset(env, seed=3)
        runs.append([pe.act(obs) for _ in range(20)])
    assert runs[0] == runs[1] and len(set(runs[0])) > 1


def make_small_local_env(env_id: str, env_config: EnvConfig) -> LocalExploreEnv:
    """Harness backend: LocalExplore-v0 with 40 px crops and a 30-command limit."""
    assert env_id == LOCAL_ENV_ID
    return LocalExploreEnv(config=LocalEnvConfig.from_env_config(env_config, crop_size_m=2.5, max_steps=30))


def test_harness_runs_cnn_in_its_env_and_counts_path_only_at_goal(
    tmp_path: Path, two_rooms: OccupancyMap, closet: OccupancyMap
) -> None:
    out = evaluate(
        [two_rooms, closet],
        ["cnn", "greedy"],
        trials=1,
        seed=0,
        out_dir=tmp_path / "ev",
        env_config=EnvConfig(sim=SimConfig(laser_noise_sigma_m=0.0), max_points=2048),
        policy_kwargs={"cnn": {"checkpoint": str(_weights(tmp_path))}},
        progress=False,
        backend=Backend(make_named_env=make_small_local_env),
    )
    with open(out / "episodes.csv", newline="") as fh:
        rows = {(r["map"], r["policy"]): r for r in csv.DictReader(fh)}
    assert len(rows) == 4 and all(not r["error"] for r in rows.values())
    # the same start for both policies
    assert rows[("two-rooms", "cnn")]["start_x_m"] == rows[("two-rooms", "greedy")]["start_x_m"]
    cnn = rows[("two-rooms", "cnn")]
    assert int(cnn["steps"]) <= 30 and int(cnn["decisions"]) == int(cnn["steps"])
    if cnn["success"] == "1":
        assert cnn["path_length_m"] != "" and cnn["termination"] == "goal"
    else:  # stopped by the command limit: no path length recorded
        assert cnn["path_length_m"] == "" and cnn["termination"] == "truncated" and int(cnn["steps"]) == 30
    closet_cnn = rows[("closet", "cnn")]  # 95% seen by the start scan: success at path 0
    assert closet_cnn["success"] == "1" and float(closet_cnn["path_length_m"]) == 0.0
    assert rows[("two-rooms", "greedy")]["success"] == "1"
    trace = np.load(out / "traces" / "two-rooms__cnn__0.npz")
    assert trace["trajectory"].shape == (int(cnn["steps"]) + 1, 3)


def _losses(run: Path) -> list[float]:
    recs = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    return [r["loss"] for r in recs if r["kind"] == "train" and r["loss"] is not None]


def test_training_kill_and_resume_matches_uninterrupted_run(tmp_path: Path, two_rooms: OccupancyMap) -> None:
    def _factory() -> LocalExploreEnv:
        return LocalExploreEnv(maps=[two_rooms], config=LOCAL)

    cfg = DQNConfig(
        total_steps=60,
        learning_starts=10,
        exploration_steps=30,
        batch_size=4,
        buffer_size=40,
        log_every=3,
        checkpoint_every=12,
        target_update_steps=10,
        n_step=2,
    )
    full = train(_factory, tmp_path / "full", net_config=SMALL, config=cfg, seed=2, learner_cls=CNNLearner)
    k = tmp_path / "k"
    killed = train(_factory, k, net_config=SMALL, config=cfg, seed=2, learner_cls=CNNLearner, stop_at_step=40)
    assert (
        killed["killed"]
        and json.loads((k / "checkpoints" / "latest.json").read_text())["checkpoint"] == "step_00000036"
    )
    res = train(_factory, k, net_config=SMALL, config=cfg, seed=2, learner_cls=CNNLearner, resume=True)
    assert res["env_steps"] == full["env_steps"] == 60 and res["updates"] == full["updates"]
    assert _losses(k) == _losses(tmp_path / "full") and len(_losses(k)) > 5
    assert (k / "cnn.safetensors").is_file() and json.loads((k / "config.json").read_text())["algo"] == "cnn"
    pol = make_policy("cnn", checkpoint=str(k))
    obs, _ = _factory().reset(seed=0)
    assert pol.act(obs) in (0, 1, 2)
