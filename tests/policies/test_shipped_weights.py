"""The weights shipped inside the package (``frontier4d/weights``): each learned policy loads them by
default and acts on a small map (the frontier policies on ExploreEnv, ``cnn`` on LocalExplore-v0)."""

from __future__ import annotations

import numpy as np
import pytest

from frontier4d.nets.weights import WEIGHTS_DIR, load_policy_weights
from frontier4d.policies import make_policy


def _shipped(name: str) -> None:
    if not (WEIGHTS_DIR / f"{name}.safetensors").is_file():
        pytest.skip(f"no {name} weights are shipped")


@pytest.mark.parametrize("name", ["dgcnn", "weight"])
def test_shipped_frontier_policy_loads_and_acts(name: str, small_env) -> None:
    _shipped(name)
    pol = make_policy(name)
    env = small_env()
    obs, info = env.reset(seed=0)
    pol.reset(env, seed=0)
    for _ in range(3):
        a = pol.act(obs)
        assert 0 <= a < int(obs["frontier_mask"].sum())
        obs, _, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            break
    assert info["path_length_m"] > 0


def test_shipped_cnn_loads_and_acts(two_rooms) -> None:
    _shipped("cnn")
    from frontier4d.env.local import LocalEnvConfig, LocalExploreEnv

    pol = make_policy("cnn")
    env = LocalExploreEnv(maps=[two_rooms], config=LocalEnvConfig())
    obs, _ = env.reset(seed=0)
    pol.reset(env, seed=0)
    actions = []
    for _ in range(30):
        a = pol.act(obs)
        actions.append(a)
        obs, *_ = env.step(a)
    assert set(actions) <= {0, 1, 2}
    q = pol.q_values(obs)
    assert q.shape == (3,) and np.isfinite(q).all()


def test_shipped_dgcnn_warm_starts_training_with_its_config(tmp_path, capsys) -> None:
    from frontier4d.cli import main

    _shipped("dgcnn")
    weights = str(WEIGHTS_DIR / "dgcnn.safetensors")
    base = ["train", "--maps", "generated:1", "--total-steps", "1", "--init-weights", weights]
    assert main([*base, "--out", str(tmp_path / "bad"), "--config", "default"]) == 1
    assert "their network differs: group_feature=True (this run: False)" in capsys.readouterr().err
    assert not (tmp_path / "bad" / "config.json").exists()
    # the same shapes as "tour", but the shipped channel is another tour's: a clear refusal naming both
    # and the preset that reads the shipped one
    shipped = load_policy_weights(weights).config.tour_channel.tour
    assert main([*base, "--out", str(tmp_path / "plain"), "--config", "tour"]) == 1
    err = capsys.readouterr().err
    assert f"another tour's ({shipped}; this run: dtour)" in err
    ours = {"ctour": "tour-committed", "stour": "tour-pieces"}[shipped]
    assert f"(--config {ours} reads it)" in err
    assert not (tmp_path / "plain" / "config.json").exists()
    # of the two presets with the shipped shapes and a committed channel, the other one is refused
    other = {"tour-committed": "tour-pieces", "tour-pieces": "tour-committed"}[ours]
    assert main([*base, "--out", str(tmp_path / "other"), "--config", other]) == 1
    assert f"another tour's ({shipped}; this run: " in capsys.readouterr().err
    assert main([*base, "--out", str(tmp_path / "ok"), "--config", ours]) == 0
    assert (tmp_path / "ok" / "dgcnn.safetensors").is_file()
