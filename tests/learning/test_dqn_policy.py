"""The ``dgcnn`` policy and the ``train`` subcommand's map handling."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from test_dqn_toyenv import MaxXEnv

from frontier4d.cli import main
from frontier4d.cli.train import check_not_test_split, default_train_maps, run_configs
from frontier4d.errors import ActionError, CheckpointError, MapError
from frontier4d.learning.dqn import DQNConfig
from frontier4d.learning.training import train
from frontier4d.nets import FrontierQNet, NetConfig
from frontier4d.nets.weights import save_policy_weights
from frontier4d.policies import make_policy

VOX = NetConfig(k=4, edge_widths=(8, 8), global_width=8, head_widths=(8,), voxel_size_m=0.5)


def _obs(points: np.ndarray, nf: int, n_max: int = 16) -> dict:
    n = len(points)
    p = np.zeros((n_max, 4), np.float32)
    p[:n] = points
    fm = np.zeros(n_max, np.int8)
    fm[:nf] = 1
    vm = np.zeros(n_max, np.int8)
    vm[:n] = 1
    return {"points": p, "frontier_mask": fm, "valid_mask": vm}


def test_no_shipped_weights_is_a_clear_error(tmp_path: Path, monkeypatch) -> None:
    import frontier4d.policies.dgcnn as module

    monkeypatch.setattr(module, "SHIPPED_WEIGHTS", tmp_path / "absent.safetensors")
    with pytest.raises(CheckpointError, match="no trained dgcnn weights are shipped.*--checkpoint"):
        make_policy("dgcnn")


def test_policy_acts_argmax_over_frontier_rows_in_obs_indices(tmp_path: Path) -> None:
    torch.manual_seed(0)
    net = FrontierQNet(VOX)
    save_policy_weights(net, tmp_path / "w.safetensors")
    pol = make_policy("dgcnn", checkpoint=str(tmp_path / "w.safetensors"))
    assert pol.name == "dgcnn"
    rng = np.random.default_rng(0)
    pts = np.zeros((12, 4), np.float32)
    pts[:, :2] = rng.uniform(0, 3, size=(12, 2))
    pts[:, 3] = rng.uniform(0, 5, size=12)
    pts[:5, 2] = 1
    pts[1, :2] = pts[0, :2] + 0.01  # same 0.5 m voxel as row 0, larger d -> dropped
    pts[1, 3] = pts[0, 3] + 1.0
    obs = _obs(pts, 5)
    q = pol.q_values(obs)
    a = pol.act(obs)
    assert 0 <= a < 5 and a != 1 and q[a] == q.max()
    assert np.isneginf(q[1]) and np.isneginf(q[5:]).all()
    with pytest.raises(ActionError):
        pol.act(_obs(pts[5:], 0))


def test_policy_loads_a_run_folder_and_rejects_wrong_architecture(tmp_path: Path) -> None:
    cfg = DQNConfig(total_steps=6, learning_starts=3, batch_size=2, log_every=3, checkpoint_every=3)
    tiny = NetConfig(k=4, edge_widths=(8,), global_width=8, head_widths=(4,), voxel_size_m=None)
    train(MaxXEnv, tmp_path / "run", net_config=tiny, config=cfg, seed=0)
    env = MaxXEnv()
    obs, _ = env.reset(seed=1)
    for ck in (tmp_path / "run", tmp_path / "run" / "checkpoints" / "step_00000006"):
        pol = make_policy("dgcnn", checkpoint=str(ck))
        assert 0 <= pol.act(obs) < int(obs["frontier_mask"].sum())
    side = tmp_path / "run" / "dgcnn.json"
    meta = json.loads(side.read_text())
    meta["net_config"]["global_width"] = 16
    side.write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="wrong architecture"):
        make_policy("dgcnn", checkpoint=str(tmp_path / "run"))
    with pytest.raises(CheckpointError, match="does not exist"):
        make_policy("dgcnn", checkpoint=str(tmp_path / "nope.safetensors"))


def test_refuses_test_split_maps(data_dir: Path) -> None:
    import csv

    rows = list(csv.DictReader(open(data_dir / "houseexpo" / "index.csv")))
    test_png = next(r for r in rows if r["in_map_id_test"] == "1" and r["format"] == "png_100ppm")
    with pytest.raises(MapError, match="test-split"):
        check_not_test_split([str(data_dir / "houseexpo" / test_png["file"])])
    with pytest.raises(MapError, match="test-split"):
        check_not_test_split(["generated:1", test_png["id"]])
    maps = default_train_maps()
    assert len(maps) == 66
    check_not_test_split(maps)  # the default maps are all train split
    assert main(["train", "--out", "/nonexistent/x", "--maps", test_png["id"]]) == 1


def test_train_says_what_it_trains_on() -> None:
    from frontier4d.cli.train import describe_train_maps

    gen = [f"generated:{i}" for i in range(16)]
    assert "no map data folder" in describe_train_maps(gen, explicit=False)
    assert "FRONTIER4D_DATA" in describe_train_maps(gen, explicit=False)
    assert "--maps given" in describe_train_maps(gen, explicit=True)
    assert "HouseExpo train split" in describe_train_maps(["a.png", "b.json"], explicit=False)


def test_named_run_configs() -> None:
    net, dqn = run_configs("paper")
    assert net.global_width == 1024 and dqn.paper_updates and dqn.prefill_teacher_prob == 0.0
    assert (
        dqn.buffer_size,
        dqn.target_update_steps,
        dqn.learning_rate,
        dqn.gamma,
        dqn.exploration_steps,
        dqn.learning_starts,
    ) == (50_000, 4_000, 1e-3, 0.99, 15_000, 3_000)
    net, dqn = run_configs("default")
    assert not dqn.paper_updates and net.voxel_size_m == 0.25
