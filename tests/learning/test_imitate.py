"""DAgger imitation of the tour teacher: labels, a short run, resume equal to an uninterrupted run,
CLI errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from safetensors.torch import load_file

from frontier4d.cli import main
from frontier4d.errors import CheckpointError, ConfigError
from frontier4d.learning.dagger import Dataset, ImitateConfig, teacher_label
from frontier4d.learning.imitate import imitate
from frontier4d.nets import FrontierQNet, NetConfig, compact_from_obs
from frontier4d.nets.weights import save_policy_weights

MAPS = ["generated:3"]


def _cfg(**kw) -> ImitateConfig:
    base = dict(iterations=2, episodes_per_iter=1, epochs=1, batch_size=8, max_decisions=6)
    return ImitateConfig(**{**base, **kw})


@pytest.fixture
def init_weights(tmp_path):
    import torch

    torch.manual_seed(0)
    net = FrontierQNet(
        NetConfig(k=8, edge_widths=(8, 8, 8, 8), global_width=16, head_widths=(8,), voxel_size_m=0.25)
    )
    path = tmp_path / "init.safetensors"
    save_policy_weights(net, path)
    return path


def test_teacher_label_maps_rows_and_falls_back_to_nearest() -> None:
    pts = np.zeros((6, 4), np.float32)
    pts[:, 0] = [0.0, 0.1, 1.0, 2.0, 5.0, 6.0]
    obs = {"points": pts, "frontier_mask": np.array([1, 1, 1, 1, 0, 0]), "valid_mask": np.ones(6)}
    cloud = compact_from_obs(obs, voxel_size_m=0.5)  # rows 0 and 1 share a voxel: row 1 is dropped
    assert list(cloud.rows[: cloud.n_frontier]) == [0, 2, 3]
    assert teacher_label(cloud, 2, pts) == 1
    assert teacher_label(cloud, 1, pts) == 0  # dropped by the voxel grid: the nearest kept point


def test_run_writes_folder_and_learns(tmp_path, init_weights) -> None:
    out = tmp_path / "run"
    imitate(out, MAPS, init_weights, _cfg(epochs=3), seed=0, log=lambda s: None)
    names = (
        "config.json",
        "metrics.jsonl",
        "dataset.npz",
        "dgcnn.safetensors",
        "dgcnn.json",
        "learning_curve.png",
    )
    for name in names:
        assert (out / name).is_file()
    recs = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in recs] == [0, 1]
    assert recs[0]["beta"] == 1.0 and recs[1]["beta"] == 0.5
    ds = Dataset.load(out / "dataset.npz")
    assert len(ds) == recs[-1]["samples"] > 0
    assert all(0 <= lab < nf for lab, nf in zip(ds.labels, ds.n_frontier, strict=True))
    # the trained weights load as a dgcnn policy checkpoint
    from frontier4d.policies import make_policy

    make_policy("dgcnn", checkpoint=str(out))


def test_resume_equals_uninterrupted(tmp_path, init_weights) -> None:
    imitate(tmp_path / "a", MAPS, init_weights, _cfg(), seed=1, log=lambda s: None)

    class Killed(Exception):
        pass

    def die(_msg: str) -> None:
        raise Killed

    with pytest.raises(Killed):  # killed right after iteration 0 was saved
        imitate(tmp_path / "b", MAPS, init_weights, _cfg(), seed=1, log=die)
    assert json.loads((tmp_path / "b" / "progress.json").read_text())["iterations_done"] == 1
    imitate(tmp_path / "b", [], "", resume=True, log=lambda s: None)
    wa = load_file(str(tmp_path / "a" / "dgcnn.safetensors"))
    wb = load_file(str(tmp_path / "b" / "dgcnn.safetensors"))
    assert wa.keys() == wb.keys()
    assert all(bool((wa[k] == wb[k]).all()) for k in wa)


def test_resume_before_the_first_iteration_finished(tmp_path, init_weights, monkeypatch) -> None:
    import frontier4d.learning.imitate as im

    real = im.train_epochs

    def killed(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(im, "train_epochs", killed)
    with pytest.raises(KeyboardInterrupt):
        imitate(tmp_path / "k", MAPS, init_weights, _cfg(iterations=1), seed=2, log=lambda s: None)
    assert not (tmp_path / "k" / "progress.json").exists()
    monkeypatch.setattr(im, "train_epochs", real)
    imitate(tmp_path / "k", [], "", resume=True, log=lambda s: None)  # starts again from the init weights
    imitate(tmp_path / "u", MAPS, init_weights, _cfg(iterations=1), seed=2, log=lambda s: None)
    wk = load_file(str(tmp_path / "k" / "dgcnn.safetensors"))
    wu = load_file(str(tmp_path / "u" / "dgcnn.safetensors"))
    assert all(bool((wk[n] == wu[n]).all()) for n in wu)


def test_errors(tmp_path, init_weights) -> None:
    with pytest.raises(CheckpointError, match="holds no config.json"):
        imitate(tmp_path / "none", [], "", resume=True)
    imitate(tmp_path / "r", MAPS, init_weights, _cfg(iterations=1), seed=0, log=lambda s: None)
    with pytest.raises(ConfigError, match="already holds a run"):
        imitate(tmp_path / "r", MAPS, init_weights, _cfg(), seed=0)
    with pytest.raises(ConfigError, match="beta_decay must be in"):
        _cfg(beta_decay=2.0).validate()


def test_bad_init_weights_fail_before_the_run_folder(tmp_path) -> None:
    with pytest.raises(CheckpointError, match="does not exist"):
        imitate(tmp_path / "r", MAPS, tmp_path / "missing.safetensors", _cfg(), seed=0)
    assert not (tmp_path / "r").exists()
    from frontier4d.policies.weight import SHIPPED_WEIGHTS

    if SHIPPED_WEIGHTS.is_file():  # the weight method's net: another architecture
        with pytest.raises(CheckpointError, match="format"):
            imitate(tmp_path / "r", MAPS, SHIPPED_WEIGHTS, _cfg(), seed=0)
        assert not (tmp_path / "r").exists()


def test_cli_errors(tmp_path, capsys) -> None:
    assert main(["imitate", "--out", str(tmp_path / "x"), "--set", "nope=1"]) == 1
    assert "unknown ImitateConfig field 'nope'" in capsys.readouterr().err
    assert main(["imitate", "--out", str(tmp_path / "x"), "--resume"]) == 1
    assert "holds no config.json" in capsys.readouterr().err
    assert (
        main(["imitate", "--out", str(tmp_path / "x"), "--resume", "--seed", "0", "--set", "epochs=2"]) == 1
    )
    assert "--resume continues the run" in capsys.readouterr().err


def test_soft_labels_and_group_channel_run(tmp_path, init_weights) -> None:
    out = tmp_path / "soft"
    cfg = _cfg(iterations=1, soft_tau_m=1.0, group_feature=True, tour={"k": 4, "min_cells": 0})
    imitate(out, MAPS, init_weights, cfg, seed=3, log=lambda s: None)
    ds = Dataset.load(out / "dataset.npz")
    assert len(ds.soft) == len(ds) > 0
    assert all(p.shape[1] == 5 for p in ds.points)  # the group channel is stored with the clouds
    several = 0
    for (rows, prob), lab, nf in zip(ds.soft, ds.labels, ds.n_frontier, strict=True):
        assert np.all((rows >= 0) & (rows < nf)) and len(np.unique(rows)) == len(rows)
        assert prob.sum() == pytest.approx(1.0) and np.all(prob > 0)
        assert rows[np.argmax(prob)] == lab or prob.max() == pytest.approx(prob[rows == lab][0])
        several += len(rows) > 1
    assert several > 0  # the tour ranked more than one stop somewhere
    from frontier4d.policies import make_policy

    pol = make_policy("dgcnn", checkpoint=str(out))
    assert pol.net.config.group_feature
    with pytest.raises(ConfigError, match="soft_tau_m must be >= 0"):
        _cfg(soft_tau_m=-1.0).validate()


def test_hard_label_dataset_of_an_older_run_loads_as_one_hot(tmp_path) -> None:
    pts = np.zeros((3, 4), np.float32)
    np.savez(
        tmp_path / "old.npz",
        points=pts,
        lengths=np.array([3]),
        n_frontier=np.array([2]),
        labels=np.array([1]),
    )
    ds = Dataset.load(tmp_path / "old.npz")
    rows, prob = ds.soft[0]
    assert list(rows) == [1] and list(prob) == [1.0]


def test_init_dataset_starts_the_aggregate(tmp_path, init_weights) -> None:
    first = tmp_path / "first"
    imitate(first, MAPS, init_weights, _cfg(iterations=1), seed=0, log=lambda s: None)
    n0 = len(Dataset.load(first / "dataset.npz"))
    with pytest.raises(ConfigError, match="does not exist"):
        imitate(tmp_path / "x", MAPS, init_weights, _cfg(init_dataset=str(tmp_path / "no.npz")), seed=0)
    with pytest.raises(ConfigError, match="columns, the net reads 5"):
        cfg = _cfg(init_dataset=str(first / "dataset.npz"), group_feature=True)
        imitate(tmp_path / "x", MAPS, init_weights, cfg, seed=0)
    assert not (tmp_path / "x").exists()
    second = tmp_path / "second"
    cfg = _cfg(iterations=1, init_dataset=str(first / "dataset.npz"), soft_tau_m=0.5)
    imitate(second, MAPS, first / "dgcnn.safetensors", cfg, seed=1, log=lambda s: None)
    rec = json.loads((second / "metrics.jsonl").read_text().splitlines()[-1])
    assert rec["samples"] == n0 + rec["new_samples"] == len(Dataset.load(second / "dataset.npz"))


def test_resume_extends_a_finished_run_as_if_it_had_been_longer(tmp_path, init_weights, capsys) -> None:
    imitate(tmp_path / "long", MAPS, init_weights, _cfg(iterations=2), seed=4, log=lambda s: None)
    imitate(tmp_path / "short", MAPS, init_weights, _cfg(iterations=1), seed=4, log=lambda s: None)
    assert main(["imitate", "--out", str(tmp_path / "short"), "--resume", "--set", "iterations=2"]) == 0
    meta = json.loads((tmp_path / "short" / "config.json").read_text())
    assert meta["config"]["iterations"] == 2
    wl = load_file(str(tmp_path / "long" / "dgcnn.safetensors"))
    ws = load_file(str(tmp_path / "short" / "dgcnn.safetensors"))
    assert all(bool((wl[k] == ws[k]).all()) for k in wl)
    capsys.readouterr()
    assert main(["imitate", "--out", str(tmp_path / "short"), "--resume", "--set", "epochs=3"]) == 1
    assert "but --set iterations=N" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="extends a resumed run"):
        imitate(tmp_path / "new", MAPS, init_weights, _cfg(), seed=0, iterations=3)


def test_privileged_teacher_episode_is_the_ptour_episode(init_weights) -> None:
    from frontier4d.config import EnvConfig
    from frontier4d.env import ExploreEnv
    from frontier4d.learning.dagger import roll_episode
    from frontier4d.nets.weights import load_policy_weights
    from frontier4d.planning.tours import TourConfig
    from frontier4d.policies import make_policy

    tour = TourConfig(hidden_min_cells=256)
    net = load_policy_weights(init_weights)
    ep = roll_episode(MAPS, EnvConfig(), net, tour, beta=1.0, seed=11, max_decisions=40)
    env = ExploreEnv(maps=MAPS)
    obs, _ = env.reset(seed=11)
    pol = make_policy("ptour")
    pol.reset(env)
    path = []
    for _ in range(ep.decisions):
        obs, _, term, trunc, info = env.step(pol.act(obs))
        path.append(info["path_length_m"])
        if term or trunc:
            break
    assert len(path) == ep.decisions and path[-1] == ep.path_m


@pytest.mark.ray
def test_rollouts_on_ray_equal_local_rollouts(tmp_path, init_weights) -> None:
    pytest.importorskip("ray")
    maps = ["generated:3:small", "generated:4:small"]
    cfg = _cfg(episodes_per_iter=3)
    imitate(tmp_path / "a", maps, init_weights, cfg, seed=2, log=lambda s: None)
    on_ray = {"workers": 2, "ray_address": "local"}
    imitate(tmp_path / "b", maps, init_weights, cfg, seed=2, log=lambda s: None, **on_ray)
    da, db = np.load(tmp_path / "a" / "dataset.npz"), np.load(tmp_path / "b" / "dataset.npz")
    assert sorted(da.files) == sorted(db.files) and len(Dataset.load(tmp_path / "a" / "dataset.npz")) > 0
    for k in da.files:
        np.testing.assert_array_equal(da[k], db[k])
    wa = load_file(str(tmp_path / "a" / "dgcnn.safetensors"))
    wb = load_file(str(tmp_path / "b" / "dgcnn.safetensors"))
    assert all(bool((wa[k] == wb[k]).all()) for k in wa)
    # --workers and --ray may change on --resume (here: extend the local run on Ray)
    imitate(tmp_path / "a", [], "", resume=True, log=lambda s: None, iterations=3, ray_address="local")
    assert json.loads((tmp_path / "a" / "progress.json").read_text())["iterations_done"] == 3


def test_imitate_without_ray_is_one_clear_error_and_no_files(tmp_path, init_weights, monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ConfigError, match=r"frontier4d\[ray\]"):
        imitate(tmp_path / "x", MAPS, init_weights, _cfg(), ray_address="local", log=lambda s: None)
    assert not (tmp_path / "x").exists()
    code = main(["imitate", "--out", str(tmp_path / "y"), "--maps", MAPS[0], "--ray", "local"])
    err = capsys.readouterr().err
    assert code != 0 and "frontier4d[ray]" in err and "Traceback" not in err
    assert not (tmp_path / "y").exists()
    with pytest.raises(ConfigError, match="workers must be an integer >= 1"):
        imitate(tmp_path / "z", MAPS, init_weights, _cfg(), workers=0, log=lambda s: None)


def test_a_swallowed_interrupt_stops_a_rollout_at_the_next_decision(init_weights, monkeypatch) -> None:
    import signal

    from frontier4d import interrupt
    from frontier4d.config import EnvConfig
    from frontier4d.learning import dagger
    from frontier4d.nets.weights import load_policy_weights
    from frontier4d.planning.tours import TourConfig

    real, labels = dagger.teacher_label, []

    def label_then_swallowed_ctrl_c(*args, **kwargs):
        labels.append(real(*args, **kwargs))
        if len(labels) == 2:
            try:
                signal.raise_signal(signal.SIGINT)
            except KeyboardInterrupt:
                pass  # lost, as inside a C routine that clears errors
        return labels[-1]

    monkeypatch.setattr(dagger, "teacher_label", label_then_swallowed_ctrl_c)
    net = load_policy_weights(init_weights)
    with interrupt.installed(), pytest.raises(KeyboardInterrupt):
        dagger.roll_episode(MAPS, EnvConfig(), net, TourConfig(), beta=1.0, seed=11, max_decisions=40)
    assert len(labels) == 2


def test_env_settings_are_the_collection_episodes_and_resume_with_the_run(
    tmp_path, init_weights, monkeypatch
) -> None:
    import frontier4d.learning.imitate as im
    from frontier4d.config import EnvConfig

    settings = {"sensor_randomization": True, "sim.laser_noise_sigma_m": 0.03}
    cfg = _cfg(iterations=1, real_map=True, env=settings)
    env = cfg.env_config()
    assert env.sim.explorable == "nearby" and env.nav.lattice_escape  # EnvConfig.real_map()'s rules
    assert env.sensor_randomization and env.sim.laser_noise_sigma_m == 0.03
    assert env.max_points == cfg.max_points  # this config's cap, not the preset's
    assert _cfg().env_config() == EnvConfig(max_points=ImitateConfig().max_points)  # default: unchanged

    seen = []
    real_roll = im.roll_episode

    def roll(maps, env_config, *a, **k):
        seen.append(env_config)
        return real_roll(maps, env_config, *a, **k)

    monkeypatch.setattr(im, "roll_episode", roll)
    imitate(tmp_path / "a", MAPS, init_weights, cfg, seed=0, log=lambda s: None)
    imitate(tmp_path / "a", [], "", resume=True, iterations=2, log=lambda s: None)
    assert len(seen) == 2 and seen[0] == seen[1] == env  # the resumed iteration rolls in the same env
    rec = json.loads((tmp_path / "a" / "config.json").read_text())["config"]
    assert rec["real_map"] is True and rec["env"] == settings


def test_bad_env_settings_are_named(tmp_path, capsys) -> None:
    with pytest.raises(ConfigError, match="ImitateConfig.env sim.nope=1: SimConfig has no field 'nope'"):
        _cfg(env={"sim.nope": 1}).validate()
    with pytest.raises(ConfigError, match="ImitateConfig.env sim.laser_range_m=-1"):
        _cfg(env={"sim.laser_range_m": -1}).validate()
    assert main(["imitate", "--out", str(tmp_path / "x"), "--env", "sim.laser_range_m"]) == 1
    assert "--env 'sim.laser_range_m': expected FIELD=VALUE" in capsys.readouterr().err
    assert main(["imitate", "--out", str(tmp_path / "x"), "--env", "max_points=0"]) == 1
    assert "ImitateConfig.env max_points=0" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    args = ["imitate", "--out", str(tmp_path / "x"), "--resume", "--env", "sensor_randomization=true"]
    assert main(args) == 1
    assert "--resume continues the run" in capsys.readouterr().err
