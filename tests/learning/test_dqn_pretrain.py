"""DQfD warm start: teacher demonstrations + TD / large-margin pretraining, on a small generated map."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from frontier4d.config import EnvConfig
from frontier4d.env import ExploreEnv
from frontier4d.errors import ConfigError
from frontier4d.learning.dqn import DQNConfig, teacher_action
from frontier4d.learning.training import shaped_reward, train
from frontier4d.maps import generate_floorplan
from frontier4d.nets import NetConfig, compact_from_obs
from frontier4d.nets.weights import load_policy_weights

NET = NetConfig(k=8, edge_widths=(16, 16), global_width=32, head_widths=(32,), voxel_size_m=0.25)


def _env() -> ExploreEnv:
    return ExploreEnv(maps=[generate_floorplan(5, size="small")], config=EnvConfig(max_points=4096))


def test_pretrained_policy_matches_the_teacher_on_held_out_states(tmp_path: Path) -> None:
    cfg = DQNConfig(
        total_steps=1,
        learning_starts=10,
        pretrain_demos=240,
        pretrain_updates=150,
        batch_size=16,
        learning_rate=3e-3,
        log_every=50,
        buffer_size=100,
    )
    res = train(_env, tmp_path / "run", net_config=NET, config=cfg, seed=0)
    assert res["env_steps"] == 1
    recs = [json.loads(line) for line in (tmp_path / "run" / "pretrain.jsonl").read_text().splitlines()]
    demo = [r for r in recs if r["kind"] == "demo_episode"]
    pre = [r for r in recs if r["kind"] == "pretrain"]
    assert demo[-1]["demo_steps"] == 240 and pre[-1]["update"] == 150
    assert pre[-1]["margin_loss"] < pre[0]["margin_loss"]
    net = load_policy_weights(tmp_path / "run" / "dgcnn.safetensors")
    # held-out states: teacher episodes with seeds never used for demonstrations
    env = _env()
    hits, chance, n = 0, 0.0, 0
    for ep in range(3):
        obs, _ = env.reset(seed=10_000 + ep)
        while obs["frontier_mask"].any() and n < 120:
            c = compact_from_obs(obs, NET.voxel_size_m, k=NET.k)
            with torch.no_grad():
                a = int(net.forward_packed(net.pack([c])).argmax())
            t = teacher_action(c)
            hits += a == t
            chance += 1.0 / c.n_frontier
            n += 1
            obs, _, term, trunc, _ = env.step(int(c.rows[t]))
            if term or trunc:
                break
    assert n >= 60
    assert hits / n > 0.6 and hits / n > 10 * chance / n  # observed: ~0.72 vs chance ~0.024
    # resuming the finished run does not repeat the pretraining
    train(_env, tmp_path / "run", net_config=NET, config=DQNConfig(total_steps=2), resume=True)
    recs2 = (tmp_path / "run" / "pretrain.jsonl").read_text().splitlines()
    assert len(recs2) == len(recs)


def test_reward_shaping_by_hand() -> None:
    prev = {"path_length_m": 2.0, "explored_ratio": 0.30}
    info = {"path_length_m": 5.5, "explored_ratio": 0.42}
    assert shaped_reward(1.25, prev, info, DQNConfig()) == 1.25
    cfg = DQNConfig(env_reward_weight=0.0, path_reward_per_m=0.1, explored_reward=10.0)
    assert shaped_reward(1.25, prev, info, cfg) == pytest.approx(-0.35 + 1.2)
    cfg = DQNConfig(env_reward_weight=0.5, path_reward_per_m=0.2)
    assert shaped_reward(1.0, prev, info, cfg) == pytest.approx(0.5 - 0.7)
    with pytest.raises(ConfigError):
        DQNConfig(pretrain_updates=5).validate()
    with pytest.raises(ConfigError):
        DQNConfig(margin=-1.0).validate()
    assert np.isfinite(shaped_reward(0.0, {}, {}, cfg))
