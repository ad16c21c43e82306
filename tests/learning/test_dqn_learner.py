"""Double-DQN learner: identity task learned, deterministic losses, kill + resume, targets, replay."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file
from test_dqn_toyenv import MaxXEnv

from frontier4d.errors import CheckpointError, ConfigError
from frontier4d.learning.dqn import (
    DQNConfig,
    DQNLearner,
    NStepAccumulator,
    linear_epsilon,
    margin_loss,
    teacher_action,
)
from frontier4d.learning.replay import ReplayBuffer, StateReplay
from frontier4d.learning.training import train
from frontier4d.nets import CompactCloud, FrontierQNet, NetConfig, collate, compact_from_obs, spatial_knn
from frontier4d.nets.weights import load_policy_weights, save_policy_weights

TINY = NetConfig(k=8, edge_widths=(16, 16), global_width=32, head_widths=(32,), voxel_size_m=None)
FAST = DQNConfig(
    total_steps=300,
    learning_starts=48,
    exploration_steps=120,
    target_update_steps=50,
    gamma=0.5,
    learning_rate=3e-3,
    batch_size=32,
    log_every=10,
    checkpoint_every=10**6,
    buffer_size=5000,
)


def same_weights(a: Path, b: Path) -> bool:
    """Whether two safetensors files hold the same tensors, bit for bit."""
    wa, wb = load_file(str(a)), load_file(str(b))
    return wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)


def _losses(run: Path) -> list[float]:
    return [
        json.loads(line)["loss"]
        for line in (run / "metrics.jsonl").read_text().splitlines()
        if json.loads(line)["kind"] == "train" and json.loads(line)["loss"] is not None
    ]


def test_identity_task_is_learned(tmp_path: Path) -> None:
    """Reward 1 for the frontier point of largest x: after 300 decisions the greedy policy is right far
    above chance (chance = mean 1/n_frontier ~ 0.19)."""
    res = train(MaxXEnv, tmp_path, net_config=TINY, config=FAST, seed=0)
    assert res["env_steps"] == 300 and not res["killed"]
    assert (tmp_path / "learning_curve.png").is_file() and (tmp_path / "config.json").is_file()
    net = load_policy_weights(tmp_path / "dgcnn.safetensors")
    env = MaxXEnv()
    obs, _ = env.reset(seed=987)
    hits, chance, n = 0, 0.0, 300
    for _ in range(n):
        c = compact_from_obs(obs)
        with torch.no_grad():
            a = int(net(*collate([(c.points, c.n_frontier)]))[0].argmax())
        hits += a == env.best_action()
        chance += 1.0 / c.n_frontier
        obs, _, term, _, _ = env.step(a)
        if term:
            obs, _ = env.reset()
    assert hits / n > 0.5 > 2 * chance / n


def test_same_seed_same_losses(tmp_path: Path) -> None:
    cfg = DQNConfig(
        total_steps=60,
        learning_starts=20,
        exploration_steps=40,
        target_update_steps=15,
        batch_size=8,
        log_every=5,
        checkpoint_every=10**6,
        buffer_size=100,
    )
    train(MaxXEnv, tmp_path / "a", net_config=TINY, config=cfg, seed=7)
    train(MaxXEnv, tmp_path / "b", net_config=TINY, config=cfg, seed=7)
    train(MaxXEnv, tmp_path / "c", net_config=TINY, config=cfg, seed=8)
    la, lb, lc = _losses(tmp_path / "a"), _losses(tmp_path / "b"), _losses(tmp_path / "c")
    assert len(la) == 9 and la == lb
    assert la != lc


def test_kill_and_resume_matches_uninterrupted_run(tmp_path: Path) -> None:
    cfg = DQNConfig(
        total_steps=66,
        learning_starts=12,
        exploration_steps=30,
        target_update_steps=20,
        batch_size=4,
        log_every=3,
        checkpoint_every=15,
        buffer_size=40,
        n_step=2,
    )
    full = train(MaxXEnv, tmp_path / "full", net_config=TINY, config=cfg, seed=3)
    killed = train(MaxXEnv, tmp_path / "k", net_config=TINY, config=cfg, seed=3, stop_at_step=40)
    assert killed["killed"] and killed["env_steps"] == 40
    assert not (tmp_path / "k" / "dgcnn.safetensors").exists()
    latest = json.loads((tmp_path / "k" / "checkpoints" / "latest.json").read_text())["checkpoint"]
    assert latest == "step_00000030"  # episode ends (3-step episodes) >= 15 steps apart: 15, 30
    seen: list[dict] = []
    resumed = train(
        MaxXEnv, tmp_path / "k", net_config=TINY, config=cfg, seed=3, resume=True, progress=seen.append
    )
    assert seen[0]["step"] == 33  # counters continue from the checkpoint, not from 0
    assert resumed["env_steps"] == full["env_steps"] == 66
    assert resumed["episodes"] == full["episodes"] == 22
    assert resumed["updates"] == full["updates"]
    assert _losses(tmp_path / "k") == _losses(tmp_path / "full")
    assert same_weights(tmp_path / "full" / "dgcnn.safetensors", tmp_path / "k" / "dgcnn.safetensors")
    # only the last keep_checkpoints folders remain, no temporary ones
    names = sorted(p.name for p in (tmp_path / "k" / "checkpoints").iterdir())
    assert names == ["latest.json", "step_00000060", "step_00000066"]


def test_a_run_killed_before_its_first_checkpoint_resumes_from_step_0(tmp_path: Path) -> None:
    """It used to be refused ("nothing to continue"), and a new run in the same folder too ("already
    holds a run"): the folder had to be deleted by hand."""
    cfg = DQNConfig(
        total_steps=30, learning_starts=6, batch_size=2, log_every=3, checkpoint_every=20, buffer_size=40
    )
    full = train(MaxXEnv, tmp_path / "full", net_config=TINY, config=cfg, seed=4)
    killed = train(MaxXEnv, tmp_path / "k", net_config=TINY, config=cfg, seed=4, stop_at_step=10)
    assert killed["killed"] and not (tmp_path / "k" / "checkpoints" / "latest.json").exists()
    assert _losses(tmp_path / "k")  # metrics lines of the killed run, to be dropped
    # the seed given here is not the run's: the saved config.json rules
    resumed = train(MaxXEnv, tmp_path / "k", net_config=TINY, config=cfg, seed=99, resume=True)
    assert resumed["env_steps"] == full["env_steps"] and resumed["updates"] == full["updates"]
    assert _losses(tmp_path / "k") == _losses(tmp_path / "full")
    assert same_weights(tmp_path / "full" / "dgcnn.safetensors", tmp_path / "k" / "dgcnn.safetensors")


def test_a_run_from_init_weights_killed_before_its_first_checkpoint_is_refused(tmp_path: Path) -> None:
    cfg = DQNConfig(total_steps=30, learning_starts=6, batch_size=2, log_every=3, checkpoint_every=20)
    train(MaxXEnv, tmp_path / "a", net_config=TINY, config=cfg, seed=4)
    init = tmp_path / "a" / "dgcnn.safetensors"
    train(MaxXEnv, tmp_path / "k", net_config=TINY, config=cfg, seed=4, stop_at_step=10, init_weights=init)
    with pytest.raises(CheckpointError, match="no checkpoint yet .* started from .*--init-weights"):
        train(MaxXEnv, tmp_path / "k", net_config=TINY, config=cfg, resume=True)


def test_run_folder_errors(tmp_path: Path) -> None:
    cfg = DQNConfig(total_steps=6, learning_starts=3, batch_size=2, log_every=3)
    with pytest.raises(CheckpointError, match="no config.json"):
        train(MaxXEnv, tmp_path / "none", net_config=TINY, config=cfg, resume=True)
    train(MaxXEnv, tmp_path / "r", net_config=TINY, config=cfg, seed=0, stop_at_step=2)
    with pytest.raises(ConfigError, match="already holds a run"):
        train(MaxXEnv, tmp_path / "r", net_config=TINY, config=cfg)
    meta = json.loads((tmp_path / "r" / "config.json").read_text())
    assert meta["seed"] == 0 and meta["git_revision"] and meta["net_config"]["k"] == 8


def test_env_that_fails_to_build_leaves_no_run_folder(tmp_path: Path) -> None:
    """A bad map fails before the fresh run folder is written, so the same command can be re-run."""
    from frontier4d.errors import MapError

    def bad_env():
        raise MapError("no such map: nowhere.png")

    cfg = DQNConfig(total_steps=6, learning_starts=3, batch_size=2, log_every=3)
    with pytest.raises(MapError, match="nowhere"):
        train(bad_env, tmp_path / "r", net_config=TINY, config=cfg)
    assert not (tmp_path / "r" / "config.json").exists()
    train(MaxXEnv, tmp_path / "r", net_config=TINY, config=cfg, seed=0)
    assert (tmp_path / "r" / "config.json").exists()


def _cloud(points: list[list[float]], nf: int) -> CompactCloud:
    p = np.array(points, dtype=np.float32)
    return CompactCloud(points=p, n_frontier=nf, rows=np.arange(len(p)))


def test_double_dqn_target_by_hand() -> None:
    """G = r + gamma^n * Q_target(X', argmax_f Q_online(X', f)); no bootstrap when terminated."""
    cfg = DQNConfig(loss="mse", buffer_size=10, gamma=0.9)
    lr = DQNLearner(TINY, cfg, seed=0)
    with torch.no_grad():  # make the target net differ from the online net
        for p in lr.target.parameters():
            p.add_(0.3 * torch.randn_like(p))
    s = _cloud([[0, 0, 1, 1], [1, 0, 1, 2], [0, 1, 0, 3]], 2)
    s2 = _cloud([[0, 0, 1, 1], [2, 0, 1, 2], [1, 1, 1, 2], [0, 2, 0, 3]], 3)
    lr.store(s, 1, 0.5, s2, False, 0.81)
    lr.store(s, 0, 2.0, s2, True, 0.0)
    assert lr.buffer.n_states == 2  # each state stored once
    batch = lr.buffer.sample(2, np.random.default_rng(0))
    loss, q_sa = lr.td_loss(batch)
    with torch.no_grad():
        q_on = lr.q(*collate([(s2.points, 3)]))[0, :3]
        q_tg = lr.target(*collate([(s2.points, 3)]))[0, :3]
        q_s = lr.q(*collate([(s.points, 2)]))[0, :2]
    want = []
    for a, r, term in zip(batch.actions, batch.rewards, batch.terminated, strict=True):
        g = r + (0.0 if term else 0.81 * float(q_tg[int(q_on.argmax())]))
        want.append((float(q_s[a]) - g) ** 2)
    assert loss.item() == pytest.approx(np.mean(want), rel=1e-5)
    assert q_sa.tolist() == pytest.approx([float(q_s[a]) for a in batch.actions], rel=1e-5)


def test_margin_loss_by_hand() -> None:
    """J_E = max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E), mean over demonstration rows only."""
    qf = torch.tensor([1.0, 0.5, 0.9, 2.0, -1.0, 0.0], requires_grad=True)
    offs = np.array([0, 3, 4, 6])  # clouds of 3, 1 and 2 frontier rows
    seg = torch.tensor([0, 0, 0, 1, 2, 2])
    actions = np.array([0, 0, 0])  # expert rows 0, 3, 4
    q_sa = qf[torch.tensor([0, 3, 4])]
    demo = np.array([True, True, True])
    je = margin_loss(qf, q_sa, offs, seg, actions, demo, margin=0.8)
    # cloud 0: max(1.0, 0.5 + 0.8, 0.9 + 0.8) - 1.0 = 0.7; cloud 1: 0; cloud 2: (0.0 + 0.8) - (-1.0) = 1.8
    assert je.item() == pytest.approx((0.7 + 0.0 + 1.8) / 3)
    je.backward()
    assert qf.grad.tolist() == pytest.approx([-1 / 3, 0, 1 / 3, 0, -1 / 3, 1 / 3])
    only_first = margin_loss(qf, q_sa, offs, seg, actions, np.array([True, False, False]), margin=0.8)
    assert only_first.item() == pytest.approx(0.7)


def test_state_replay_shares_states_and_roundtrips(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    clouds = []
    for i in range(7):
        p = rng.normal(size=(i + 3, 4)).astype(np.float32)
        clouds.append(
            CompactCloud(points=p, n_frontier=2, rows=np.arange(len(p)), graph=spatial_knn(p[:, :2], 4))
        )
    buf = StateReplay(4, "float16")
    for i in range(6):  # a 6-step episode, wraps around the 4-slot ring
        buf.add(clouds[i], 1, float(i), clouds[i + 1], i == 5, 0.0 if i == 5 else 0.99)
    assert len(buf) == 4 and buf.pos == 2
    assert buf.n_states == 5  # 4 transitions over states 2..6, each stored once
    buf.save(tmp_path / "r.npz")
    back = StateReplay.load(tmp_path / "r.npz")
    a, b = buf.sample(9, np.random.default_rng(1)), back.sample(9, np.random.default_rng(1))
    assert a.rewards.tolist() == b.rewards.tolist() and back.dtype == np.float16
    assert sorted(set(a.rewards.tolist())) <= [2.0, 3.0, 4.0, 5.0]
    for x, y in zip(a.obs + a.next_obs, b.obs + b.next_obs, strict=True):
        assert np.array_equal(x[0], y[0]) and x[1] == y[1] and np.array_equal(x[2], y[2])
    i = int(np.flatnonzero(a.rewards == 5.0)[0]) if 5.0 in a.rewards else None
    if i is not None:
        np.testing.assert_array_equal(a.next_obs[i][2], clouds[6].graph)
    assert back.n_states == 5 and not a.demo.any()
    with pytest.raises(ConfigError):
        buf.add(clouds[0], 2, 0.0, clouds[1], False, 0.9)  # only 2 frontier rows
    (tmp_path / "bad.npz").write_bytes(b"not an npz")
    with pytest.raises(CheckpointError):
        StateReplay.load(tmp_path / "bad.npz")


def test_nstep_returns_by_hand() -> None:
    acc = NStepAccumulator(2, 0.5)
    c = [_cloud([[i, 0, 1, 1]], 1) for i in range(4)]
    assert acc.push(c[0], 0, 1.0, c[1], False, False) == []
    out = acc.push(c[1], 0, 2.0, c[2], False, False)
    assert len(out) == 1 and out[0][0] is c[0] and out[0][2] == 2.0 and out[0][3] is c[2]
    assert out[0][5] == 0.25 and not out[0][4]
    out = acc.push(c[2], 0, 4.0, c[3], True, True)  # terminal: flush, no bootstrap
    assert [o[2] for o in out] == [2.0 + 2.0, 4.0]
    assert all(o[4] and o[5] == 0.0 and o[3] is c[3] for o in out)


def test_replay_roundtrip_and_dtype(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(3, "float16")
    for i in range(5):  # wraps around
        n = i + 2
        buf.add(rng.normal(size=(n, 4)), 1, 0, float(i), rng.normal(size=(n + 1, 4)), 1, i == 4, 0.99)
    assert len(buf) == 3 and buf.pos == 2
    buf.save(tmp_path / "r.npz")
    back = ReplayBuffer.load(tmp_path / "r.npz")
    a = buf.sample(6, np.random.default_rng(1))
    b = back.sample(6, np.random.default_rng(1))
    assert a.rewards.tolist() == b.rewards.tolist() and back.dtype == np.float16
    assert all(np.array_equal(x[0], y[0]) for x, y in zip(a.obs, b.obs, strict=True))
    assert sorted(set(a.rewards.tolist())) <= [2.0, 3.0, 4.0]
    with pytest.raises(ConfigError):
        buf.add(np.zeros((2, 4)), 1, 1, 0.0, np.zeros((2, 4)), 1, False, 0.9)
    (tmp_path / "bad.npz").write_bytes(b"not an npz")
    with pytest.raises(CheckpointError):
        ReplayBuffer.load(tmp_path / "bad.npz")


def test_epsilon_schedule_and_teacher() -> None:
    cfg = DQNConfig(exploration_steps=100, epsilon_start=1.0, epsilon_end=0.1)
    assert linear_epsilon(0, cfg) == 1.0
    assert linear_epsilon(50, cfg) == pytest.approx(0.55)
    assert linear_epsilon(10**6, cfg) == pytest.approx(0.1)
    assert teacher_action(_cloud([[0, 0, 1, 5], [1, 0, 1, 2], [2, 0, 1, 3], [0, 0, 0, 0.1]], 3)) == 1
    with pytest.raises(ConfigError):
        DQNConfig(loss="l1").validate()


def test_wrong_architecture_checkpoint_is_a_clear_error(tmp_path: Path) -> None:
    net = FrontierQNet(TINY)
    save_policy_weights(net, tmp_path / "w.safetensors")
    assert load_policy_weights(tmp_path / "w.safetensors").config == TINY
    side = json.loads((tmp_path / "w.json").read_text())
    side["net_config"]["edge_widths"] = [16, 16, 16]
    (tmp_path / "w.json").write_text(json.dumps(side))
    with pytest.raises(CheckpointError, match="wrong architecture"):
        load_policy_weights(tmp_path / "w.safetensors")
    (tmp_path / "w.json").unlink()
    with pytest.raises(CheckpointError, match="sidecar"):
        load_policy_weights(tmp_path / "w.safetensors")
    (tmp_path / "x.safetensors").write_bytes(b"garbage")
    (tmp_path / "x.json").write_text(
        json.dumps({"format": "frontier4d-dgcnn-v1", "net_config": TINY.to_dict()})
    )
    with pytest.raises(CheckpointError, match="safetensors"):
        load_policy_weights(tmp_path / "x.safetensors")


def test_init_weights_warm_starts_a_new_run(tmp_path: Path) -> None:
    cfg = DQNConfig(total_steps=6, learning_starts=3, batch_size=2, log_every=3, checkpoint_every=10**6)
    train(MaxXEnv, tmp_path / "a", net_config=TINY, config=cfg, seed=0)
    weights = tmp_path / "a" / "dgcnn.safetensors"
    zero = DQNConfig(total_steps=1, learning_starts=10, batch_size=2, log_every=1, checkpoint_every=10**6)
    train(MaxXEnv, tmp_path / "b", net_config=TINY, config=zero, seed=1, init_weights=weights)
    assert same_weights(weights, tmp_path / "b" / "dgcnn.safetensors")  # no update ran: the init weights
    wide = dataclasses.replace(TINY, edge_widths=tuple(2 * w for w in TINY.edge_widths))
    with pytest.raises(CheckpointError, match=r"do not fit.*edge_widths=\(16, 16\) \(this run: \(32, 32\)\)"):
        train(MaxXEnv, tmp_path / "c", net_config=wide, config=zero, seed=1, init_weights=weights)
    assert not (tmp_path / "c" / "config.json").exists()  # refused before anything was written
    with pytest.raises(ConfigError, match="cannot be combined with resume"):
        train(MaxXEnv, tmp_path / "a", net_config=TINY, config=zero, resume=True, init_weights=weights)
