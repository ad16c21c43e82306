"""The weight method: network, weight -> frontier by the cost method, policy, training pipeline."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from frontier4d.errors import ActionError, CheckpointError, ConfigError
from frontier4d.learning.dqn import DQNConfig
from frontier4d.learning.training import train
from frontier4d.learning.weight_learner import WeightActionEnv, WeightLearner
from frontier4d.nets import collate
from frontier4d.nets.weightnet import WeightNetConfig, WeightQNet
from frontier4d.nets.weights import save_net_weights
from frontier4d.policies import make_policy
from frontier4d.policies.classic import CostPolicy

TINY = WeightNetConfig(
    weights=(0.0, 0.5, 1.0), k=4, edge_widths=(8, 8), global_width=8, head_widths=(8,), voxel_size_m=0.25
)


def test_no_shipped_weights_is_a_clear_error(tmp_path: Path, monkeypatch) -> None:
    import frontier4d.policies.weight as module

    monkeypatch.setattr(module, "SHIPPED_WEIGHTS", tmp_path / "absent.safetensors")
    with pytest.raises(CheckpointError, match="no trained weights of the weight policy.*--algo weight"):
        make_policy("weight")


def test_weight_net_shapes_and_padding_invariance() -> None:
    torch.manual_seed(0)
    net = WeightQNet(TINY)
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 4, size=(9, 4)).astype(np.float32)
    b = rng.uniform(0, 4, size=(25, 4)).astype(np.float32)
    a[:3, 2] = 1
    b[:6, 2] = 1
    with torch.no_grad():
        alone = net(*collate([(a, 3)]))
        both = net(*collate([(a, 3), (b, 6)]))
    assert alone.shape == (1, 3) and both.shape == (2, 3)
    torch.testing.assert_close(alone[0], both[0], rtol=0, atol=1e-5)
    with pytest.raises(ConfigError, match="weights"):
        WeightNetConfig(weights=(0.5, 1.5)).validate()
    assert WeightNetConfig.from_dict(TINY.to_dict()) == TINY


def test_policy_is_the_cost_method_with_the_argmax_weight(tmp_path: Path, small_env) -> None:
    torch.manual_seed(1)
    save_net_weights(WeightQNet(TINY), tmp_path / "w.safetensors", "frontier4d-weight-v1")
    pol = make_policy("weight", checkpoint=str(tmp_path / "w.safetensors"))
    assert pol.name == "weight"
    env = small_env()
    obs, _ = env.reset(seed=4)
    with pytest.raises(ConfigError, match="the weight policy needs reset"):
        pol.act(obs)
    pol.reset(env, seed=9)
    q = pol.q_values(obs)
    w = TINY.weights[int(np.argmax(q))]
    a = pol.act(obs)
    assert pol.last_weight == w
    ref = CostPolicy(weight=w)
    ref.reset(env, seed=9)
    assert a == ref.act(obs) and obs["frontier_mask"][a] == 1
    obs, *_ = env.step(a)  # the chosen row is a valid frontier action
    save_net_weights(WeightQNet(TINY), tmp_path / "x.safetensors", "frontier4d-cnn-v1")
    with pytest.raises(CheckpointError, match="format"):
        make_policy("weight", checkpoint=str(tmp_path / "x.safetensors"))


def test_weight_action_env_equals_the_cost_method(small_env) -> None:
    wenv = WeightActionEnv(small_env(), (0.2, 0.5))
    obs, _ = wenv.reset(seed=3)
    env = small_env()
    obs2, _ = env.reset(seed=3)
    cost = CostPolicy(weight=0.5)
    cost.reset(env, seed=int(env.np_random.integers(2**31 - 1)))  # the wrapper's k-means seed draw
    for _ in range(3):
        o1, r1, t1, _, i1 = wenv.step(1)
        o2, r2, t2, _, i2 = env.step(cost.act(obs2))
        obs2 = o2
        assert r1 == r2 and i1["explored_ratio"] == i2["explored_ratio"] and i1["weight"] == 0.5
        assert np.array_equal(o1["points"], o2["points"])
        if t1:
            break
    with pytest.raises(ActionError, match="weight index"):
        wenv.step(2)


def test_training_pipeline_checkpoints_resumes_and_loads(tmp_path: Path, small_env) -> None:
    def _factory() -> WeightActionEnv:
        return WeightActionEnv(small_env(), TINY.weights)

    cfg = DQNConfig(
        total_steps=30,
        learning_starts=4,
        exploration_steps=6,
        batch_size=4,
        buffer_size=50,
        log_every=2,
        checkpoint_every=1,
        target_update_steps=5,
    )
    run = tmp_path / "run"
    killed = train(
        _factory, run, net_config=TINY, config=cfg, seed=0, learner_cls=WeightLearner, stop_at_step=18
    )
    assert killed["killed"] and (run / "checkpoints" / "latest.json").is_file()
    meta = json.loads((run / "config.json").read_text())
    assert meta["algo"] == "weight" and meta["net_config"]["weights"] == [0.0, 0.5, 1.0]
    res = train(_factory, run, net_config=TINY, config=cfg, resume=True, learner_cls=WeightLearner)
    assert res["env_steps"] >= 30 and not res["killed"]
    assert (run / "weight.safetensors").is_file() and not (run / "dgcnn.safetensors").exists()
    for ck in (run, run / "weight.safetensors"):
        pol = make_policy("weight", checkpoint=str(ck))
        env = small_env()
        obs, _ = env.reset(seed=1)
        pol.reset(env, seed=0)
        assert obs["frontier_mask"][pol.act(obs)] == 1
    with pytest.raises(CheckpointError, match="--algo weight"):
        train(_factory, run, net_config=TINY, config=cfg, resume=True)  # the dgcnn learner
