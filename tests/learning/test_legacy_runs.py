"""Run folders written before ``NetConfig`` named its tour channel (``tour_commit_m`` / ``tour_split_m`` /
``dead_ends`` keys, the ``--config stour`` setup) resume as the run they were."""

from __future__ import annotations

import json

from frontier4d.cli import main
from frontier4d.nets.netconfig import LEGACY_CHANNEL_TOURS


def _legacy(config: dict) -> dict:
    """``config.json`` of a run as the older versions wrote it."""
    net = dict(config["net_config"])
    channel, mask = net.pop("tour_channel"), net.pop("action_mask")
    commit, split = {v: k for k, v in LEGACY_CHANNEL_TOURS.items()}[channel["tour"]]
    net.update(tour_feature=True, tour_prior=channel["prior"], tour_commit_m=commit, tour_split_m=split)
    net["dead_ends"] = mask == "dead_ends"
    return {**config, "net_config": net, "setup": {"tour-pieces": "stour"}[config["setup"]]}


def test_a_legacy_training_run_resumes_as_it_was(tmp_path) -> None:
    steps = ["--set", "learning_starts=2", "--set", "batch_size=2", "--set", "checkpoint_every=2", "--quiet"]
    start = ["train", "--maps", "generated:1", "--config", "tour-pieces", "--dead-ends", *steps]
    for name in ("new", "old"):
        assert main([*start, "--total-steps", "3", "--out", str(tmp_path / name)]) == 0
    cfg = tmp_path / "old" / "config.json"
    cfg.write_text(json.dumps(_legacy(json.loads(cfg.read_text())), indent=2))
    for name in ("new", "old"):
        assert (
            main(["train", "--resume", "--total-steps", "5", "--out", str(tmp_path / name), "--quiet"]) == 0
        )
    new, old = (tmp_path / n / "dgcnn.safetensors" for n in ("new", "old"))
    assert new.read_bytes() == old.read_bytes()
    assert json.loads((tmp_path / "old" / "config.json").read_text())["setup"] == "stour"  # left as it was
