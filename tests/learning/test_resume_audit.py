"""Resume audit of the training loops: a run killed at any point resumes to exactly the losses (and
weights) of an uninterrupted run.

What the other tests leave open: ``train`` killed between checkpoints where a checkpoint does not fall
on a ``log_every`` boundary (the existing kill tests align the two), a real SIGKILL of ``frontier4d
train``, ``imitate`` killed while an iteration's files were being written, and ``imitate`` on two local
processes against one.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from test_dqn_learner import TINY, same_weights
from test_dqn_toyenv import MaxXEnv

import frontier4d.learning.imitate as im
from frontier4d.learning.dqn import DQNConfig
from frontier4d.learning.training import train
from frontier4d.nets import FrontierQNet, NetConfig
from frontier4d.nets.weights import save_policy_weights

TIMING = ("env_steps_per_s", "updates_per_s", "rollout_s", "total_s")


def _metrics(run: Path) -> list[dict]:
    recs = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    return [{k: v for k, v in r.items() if k not in TIMING} for r in recs]


# ------------------------------------------------------------------------------------------------ train


def test_train_resume_between_log_lines_logs_the_uninterrupted_losses(tmp_path: Path) -> None:
    """3-step episodes, a metrics line every 4 steps, a checkpoint at the first episode end 14 steps after
    the last (15, 30): the line at step 16 averages the updates of steps 13-16, three of them before the
    checkpoint. A resumed run used to average only steps 16's (its window started empty)."""
    cfg = DQNConfig(
        total_steps=45,
        learning_starts=6,
        exploration_steps=30,
        target_update_steps=10,
        batch_size=4,
        log_every=4,
        checkpoint_every=14,
        buffer_size=40,
    )
    full = train(MaxXEnv, tmp_path / "full", net_config=TINY, config=cfg, seed=5)
    killed = train(MaxXEnv, tmp_path / "k", net_config=TINY, config=cfg, seed=5, stop_at_step=25)
    assert killed["killed"]
    latest = json.loads((tmp_path / "k" / "checkpoints" / "latest.json").read_text())["checkpoint"]
    assert latest == "step_00000015" and 15 % cfg.log_every != 0  # between two metrics lines
    resumed = train(MaxXEnv, tmp_path / "k", net_config=TINY, config=cfg, seed=5, resume=True)
    assert resumed["updates"] == full["updates"]
    assert _metrics(tmp_path / "k") == _metrics(tmp_path / "full")
    assert same_weights(tmp_path / "full" / "dgcnn.safetensors", tmp_path / "k" / "dgcnn.safetensors")


TRAIN_ARGS = [
    "--maps",
    "generated:0:small",
    "--total-steps",
    "60",
    "--set",
    "learning_starts=10",
    "--set",
    "checkpoint_every=20",
    "--set",
    "log_every=7",
    "--set",
    "buffer_size=200",
    "--set",
    "batch_size=4",
    "--device",
    "cpu",
    "--quiet",
]


@pytest.mark.slow
def test_train_cli_killed_by_sigkill_resumes_to_the_uninterrupted_run(tmp_path: Path) -> None:
    """``frontier4d train`` killed outright after its first checkpoint and a metrics line more, then
    ``--resume``: the same metrics (timings aside) and final weights as a run never killed."""
    cli = [sys.executable, "-m", "frontier4d.cli", "train"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    subprocess.run(
        [*cli, "--out", str(tmp_path / "full"), *TRAIN_ARGS], env=env, check=True, capture_output=True
    )
    run = tmp_path / "k"
    proc = subprocess.Popen([*cli, "--out", str(run), *TRAIN_ARGS], env=env, stdout=subprocess.DEVNULL)
    latest, metrics = run / "checkpoints" / "latest.json", run / "metrics.jsonl"
    try:
        lines_at_checkpoint = None
        deadline = time.monotonic() + 120
        while proc.poll() is None and time.monotonic() < deadline:
            if lines_at_checkpoint is None and latest.exists():
                lines_at_checkpoint = metrics.read_bytes().count(b"\n")
            if lines_at_checkpoint is not None and metrics.read_bytes().count(b"\n") > lines_at_checkpoint:
                break
            time.sleep(0.01)
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait() == -signal.SIGKILL, "the run ended before it could be killed"
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not (run / "dgcnn.safetensors").exists()
    resume = [*cli, "--out", str(run), "--resume", "--total-steps", "60", "--device", "cpu", "--quiet"]
    subprocess.run(resume, env=env, check=True, capture_output=True)
    assert _metrics(run) == _metrics(tmp_path / "full")
    assert same_weights(tmp_path / "full" / "dgcnn.safetensors", run / "dgcnn.safetensors")


# ---------------------------------------------------------------------------------------------- imitate

MAPS = ["generated:3:small"]
CFG = im.ImitateConfig(iterations=2, episodes_per_iter=1, epochs=1, batch_size=8, max_decisions=6)


class _Killed(BaseException):
    """The process dying at this point: nothing after it runs, no handler catches it."""


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("imitate")
    torch.manual_seed(0)
    net = FrontierQNet(
        NetConfig(k=8, edge_widths=(8, 8, 8, 8), global_width=16, head_widths=(8,), voxel_size_m=0.25)
    )
    init = d / "init.safetensors"
    save_policy_weights(net, init)
    im.imitate(d / "full", MAPS, init, CFG, seed=1, log=lambda s: None)
    return init, d / "full"


def _after_weights(monkeypatch):
    real = im.save_policy_weights
    calls = []

    def save(net, path):
        real(net, path)
        calls.append(path)
        if len(calls) == 3:  # init.safetensors, iteration 0's, iteration 1's
            raise _Killed

    monkeypatch.setattr(im, "save_policy_weights", save)


def _after_dataset(monkeypatch):
    real = im.Dataset.save
    calls = []

    def save(self, path):
        real(self, path)
        calls.append(path)
        if len(calls) == 2:
            raise _Killed

    monkeypatch.setattr(im.Dataset, "save", save)


def _at_progress(after: bool):
    def patch(monkeypatch):
        real = im.atomic_write_text

        def write(path, text):
            last = path.name == "progress.json" and json.loads(text)["iterations_done"] == 2
            if last and not after:
                raise _Killed
            real(path, text)
            if last:
                raise _Killed

        monkeypatch.setattr(im, "atomic_write_text", write)

    return patch


def _after_metrics(monkeypatch):
    real = im.atomic_write_text

    def write(path, text):
        real(path, text)
        if path.name == "metrics.jsonl" and len(text.splitlines()) == 2:
            raise _Killed

    monkeypatch.setattr(im, "atomic_write_text", write)


@pytest.mark.parametrize(
    "kill",
    [_after_weights, _after_dataset, _at_progress(after=False), _at_progress(after=True), _after_metrics],
    ids=["after-weights", "after-dataset", "before-progress", "after-progress", "after-metrics"],
)
def test_imitate_killed_while_saving_an_iteration_resumes_to_the_uninterrupted_run(
    tmp_path, monkeypatch, uninterrupted, kill
) -> None:
    """Killed at each point of saving iteration 1: the resumed run's weights, dataset and metrics are
    those of the run never killed. The old code overwrote the weights, optimizer state and dataset
    before it recorded the iteration as done, so a resume redid iteration 1 from iteration 1's weights
    and added its episodes to the dataset twice (and listed it twice in metrics.jsonl)."""
    init, full = uninterrupted
    with monkeypatch.context() as m:
        kill(m)
        with pytest.raises(_Killed):
            im.imitate(tmp_path / "k", MAPS, init, CFG, seed=1, log=lambda s: None)
    im.imitate(tmp_path / "k", [], "", resume=True, log=lambda s: None)
    k = tmp_path / "k"
    assert json.loads((k / "progress.json").read_text())["iterations_done"] == 2
    assert _metrics(k) == _metrics(full) and [r["iteration"] for r in _metrics(k)] == [0, 1]
    assert same_weights(full / "dgcnn.safetensors", k / "dgcnn.safetensors")
    da, db = im.Dataset.load(full / "dataset.npz"), im.Dataset.load(k / "dataset.npz")
    assert da.labels == db.labels and np.array_equal(np.concatenate(da.points), np.concatenate(db.points))
    assert not (k / "next_iteration").exists()  # no staged iteration left behind


def test_imitate_rollouts_in_two_local_processes_equal_one(tmp_path, uninterrupted) -> None:
    """``workers`` chooses where the episodes roll, not what they are (the Ray test compares Ray with
    one process; this, the local process pool)."""
    init, _ = uninterrupted
    cfg = im.ImitateConfig(iterations=2, episodes_per_iter=2, epochs=1, batch_size=8, max_decisions=6)
    for name, workers in (("one", 1), ("two", 2)):
        im.imitate(tmp_path / name, MAPS, init, cfg, seed=4, log=lambda s: None, workers=workers)
    assert _metrics(tmp_path / "one") == _metrics(tmp_path / "two")
    assert same_weights(tmp_path / "one" / "dgcnn.safetensors", tmp_path / "two" / "dgcnn.safetensors")
