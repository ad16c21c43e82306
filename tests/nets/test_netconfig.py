"""``NetConfig`` describes the net's input (``TourChannel``, ``action_mask``); the planner parameters are the
planner's. Sidecars and run folders written with the old keys (``tour_feature``, ``tour_prior``,
``tour_commit_m``, ``tour_split_m``, ``dead_ends``) still load, as the same net acting the same way."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from frontier4d.errors import CheckpointError, ConfigError
from frontier4d.learning.dagger import ImitateConfig
from frontier4d.nets import NET_CONFIGS, NetConfig, TourChannel
from frontier4d.nets.netconfig import LEGACY_CHANNEL_TOURS, translate_legacy
from frontier4d.nets.weights import WEIGHTS_DIR, load_policy_weights, save_policy_weights
from frontier4d.policies import make_policy
from frontier4d.policies.dgcnn import CHANNEL_TOURS, channel_tour_config, channel_tour_name

RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"
SIDECAR_FORMATS = {
    "dgcnn.json": "frontier4d-dgcnn-v1",
    "weight.json": "frontier4d-weight-v1",
    "cnn.json": "frontier4d-cnn-v1",
}


def test_every_shipped_weight_file_loads() -> None:
    sidecars = sorted(p.name for p in WEIGHTS_DIR.glob("*.json"))
    if not sidecars:
        pytest.skip("no weights are shipped")
    assert set(sidecars) <= set(SIDECAR_FORMATS)
    for name in sidecars:
        assert json.loads((WEIGHTS_DIR / name).read_text())["format"] == SIDECAR_FORMATS[name]
        policy = make_policy(name.removesuffix(".json"))  # loads the weights through the sidecar
        assert policy.net.config.validate() is policy.net.config


def test_legacy_keys_translate_to_the_channel_and_the_mask() -> None:
    base = NetConfig().to_dict()
    legacy = {k: v for k, v in base.items() if k not in ("tour_channel", "action_mask")}
    assert NetConfig.from_dict(legacy) == NetConfig()  # a config written before the channel existed
    old = {"tour_feature": False, "tour_prior": 0.0, "tour_commit_m": 0.0, "tour_split_m": 0.0}
    assert NetConfig.from_dict({**legacy, **old, "dead_ends": False}) == NetConfig()
    for (commit, split), tour in LEGACY_CHANNEL_TOURS.items():
        keys = {"tour_feature": True, "tour_prior": 8.0, "tour_commit_m": commit, "tour_split_m": split}
        cfg = NetConfig.from_dict({**legacy, **keys, "dead_ends": True})
        assert cfg.tour_channel == TourChannel(tour, prior=8.0) and cfg.action_mask == "dead_ends"
        # the name the old fields meant is the planner whose parameters they were
        assert channel_tour_name(commit, split) == tour
        assert (channel_tour_config(cfg).commit_m, channel_tour_config(cfg).split_m) == (commit, split)
    with pytest.raises(ConfigError, match="tour_commit_m=0.5, tour_split_m=0.0 is no tour planner's"):
        translate_legacy({"tour_feature": True, "tour_commit_m": 0.5})
    assert set(CHANNEL_TOURS) == set(LEGACY_CHANNEL_TOURS.values())


def test_presets_are_named_for_the_net_and_round_trip() -> None:
    assert set(NET_CONFIGS) == {"paper", "default", "group", "tour", "tour-committed", "tour-pieces"}
    for cfg in NET_CONFIGS.values():
        assert NetConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    with pytest.raises(ConfigError, match="action_mask must be one of None, 'dead_ends'"):
        NetConfig(action_mask="pockets").validate()
    with pytest.raises(ConfigError, match="unknown TourChannel field"):
        NetConfig.from_dict({"tour_channel": {"tour": "dtour", "commit_m": 1.0}})


def test_the_shipped_legacy_sidecar_and_its_rewrite_act_alike(tmp_path, small_env) -> None:
    shipped = WEIGHTS_DIR / "dgcnn.safetensors"
    if not shipped.is_file():
        pytest.skip("no dgcnn weights are shipped")
    legacy = tmp_path / "legacy.safetensors"
    shutil.copy(shipped, legacy)
    side = json.loads(shipped.with_suffix(".json").read_text())
    net_keys = dict(side["net_config"])
    if "tour_channel" in net_keys:  # the shipped sidecar was rewritten: test the old keys all the same
        channel, mask = net_keys.pop("tour_channel"), net_keys.pop("action_mask")
        commit_split = {v: k for k, v in LEGACY_CHANNEL_TOURS.items()}[channel["tour"]]
        net_keys.update(tour_feature=True, tour_prior=channel["prior"], dead_ends=mask == "dead_ends")
        net_keys.update(tour_commit_m=commit_split[0], tour_split_m=commit_split[1])
    legacy.with_suffix(".json").write_text(json.dumps({**side, "net_config": net_keys}))
    rewritten = tmp_path / "rewritten.safetensors"
    save_policy_weights(load_policy_weights(legacy), rewritten)
    assert "tour_commit_m" not in rewritten.with_suffix(".json").read_text()
    assert load_policy_weights(rewritten).config == load_policy_weights(legacy).config

    def episode(path: Path) -> tuple[list[int], list[np.ndarray], float]:
        env = small_env()
        pol = make_policy("dgcnn", checkpoint=str(path))
        obs, info = env.reset(seed=1)
        pol.reset(env)
        actions, qs = [], []
        for _ in range(8):
            qs.append(pol.q_values(obs))
            actions.append(pol.act(obs))
            obs, _, term, trunc, info = env.step(actions[-1])
            if term or trunc:
                break
        return actions, qs, info["path_length_m"]

    a, b = episode(legacy), episode(rewritten)
    assert a[0] == b[0] and a[2] == b[2] and len(a[0]) > 2
    assert all(np.array_equal(x, y) for x, y in zip(a[1], b[1], strict=True))


def test_an_unknown_channel_tour_in_a_sidecar_is_a_checkpoint_error(tmp_path) -> None:
    path = tmp_path / "w.safetensors"
    from frontier4d.nets import FrontierQNet

    save_policy_weights(FrontierQNet(NET_CONFIGS["tour"]), path)
    side = json.loads(path.with_suffix(".json").read_text())
    side["net_config"]["tour_channel"]["tour"] = "xtour"
    path.with_suffix(".json").write_text(json.dumps(side))
    with pytest.raises(CheckpointError, match="names the tour 'xtour'"):
        make_policy("dgcnn", checkpoint=str(path))


def test_committed_training_runs_configs_load() -> None:
    configs = sorted(RESULTS.glob("training_dgcnn/*/config.json"))
    if not configs:
        pytest.skip("no committed training runs")
    channels = set()
    for path in configs:
        run = json.loads(path.read_text())
        if run.get("kind") == "imitate":
            cfg = ImitateConfig(**run["config"]).validate()
            channels.add((cfg.tour_commit_m, cfg.tour_split_m))
        else:
            NetConfig.from_dict(run["net_config"])
    assert channels <= set(LEGACY_CHANNEL_TOURS)  # each committed DAgger run's channel is a named tour
