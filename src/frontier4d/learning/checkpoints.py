"""Training checkpoints of a DQN run: ``checkpoints/step_XXXXXXXX`` (weights, Adam state, replay buffer,
RNG states, counters) written atomically, and loaded back for ``--resume``; a damaged part is one
:class:`~frontier4d.errors.CheckpointError` naming it."""

from __future__ import annotations

import dataclasses
import json
import os
import random
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file

from frontier4d.errors import CheckpointError
from frontier4d.learning.dqn import DQNLearner
from frontier4d.learning.replay import StateReplay
from frontier4d.runs import atomic_write_text, file_problem


@dataclass
class TrainState:
    """Counters kept across checkpoints."""

    env_steps: int = 0
    episodes: int = 0
    last_checkpoint_step: int = 0
    metrics_bytes: int = 0
    demo_steps: int = 0
    """Teacher demonstration transitions collected (DQfD warm start; not counted in env_steps)."""
    pretrained: bool = False
    """True once the pretraining updates are done (a resumed run does not repeat them)."""
    log_window: dict = dataclasses.field(default_factory=dict)
    """The losses, mean Qs and margin losses of the updates since the last ``train`` metrics line (a
    checkpoint falls between two lines: the first line after a resume averages the same updates as an
    uninterrupted run's)."""


def _rng_states(learner: DQNLearner) -> dict:
    py = random.getstate()
    return {"python": [py[0], list(py[1]), py[2]], "numpy": learner.rng.bit_generator.state}


def save_checkpoint(run: Path, learner: DQNLearner, state: TrainState, keep: int) -> Path:
    ckdir = run / "checkpoints"
    ckdir.mkdir(parents=True, exist_ok=True)
    final = ckdir / f"step_{state.env_steps:08d}"
    tmp = ckdir / f".tmp_step_{state.env_steps:08d}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    learner.save_weights(tmp / "model.safetensors")
    save_file(
        {k: v.detach().cpu().contiguous() for k, v in learner.target.state_dict().items()},
        str(tmp / "target.safetensors"),
    )
    torch.save(learner.optimizer.state_dict(), tmp / "optimizer.pt")
    rng_t = {"torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        rng_t["cuda"] = torch.cuda.get_rng_state()
    save_file(rng_t, str(tmp / "torch_rng.safetensors"))
    learner.buffer.save(tmp / "replay.npz")
    if learner.demos is not None:
        learner.demos.save(tmp / "demos.npz")
    (tmp / "state.json").write_text(
        json.dumps(
            {"counters": dataclasses.asdict(state), "updates": learner.updates, "rng": _rng_states(learner)}
        )
    )
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    atomic_write_text(ckdir / "latest.json", json.dumps({"checkpoint": final.name}))
    olds = sorted(p for p in ckdir.iterdir() if p.is_dir() and p.name.startswith("step_"))
    for old in olds[:-keep]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def _damaged_checkpoint(ck: Path, name: str, problem: str) -> CheckpointError:
    """The error of a checkpoint folder ``ck`` whose file ``name`` cannot be used, with what to do."""
    latest = ck.parent / "latest.json"
    earlier = sorted(p.name for p in ck.parent.glob("step_*") if p.is_dir() and p.name < ck.name)
    if earlier:
        todo = (
            f'delete that folder and write {{"checkpoint": "{earlier[-1]}"}} into {latest} to resume '
            f"from the checkpoint before it, or delete {ck.parent.parent} and start the run again"
        )
    else:
        todo = f"the run keeps no earlier checkpoint: delete {ck.parent.parent} and start the run again"
    return CheckpointError(f"--resume: checkpoint {ck} is damaged: {name} cannot be used ({problem}); {todo}")


def _checkpoint_part(ck: Path, name: str, read: Callable[[Path], Any]) -> Any:
    """``read(ck / name)``; any failure (a missing, empty, truncated or foreign file: the file readers
    raise many error types) is one CheckpointError naming the file and what to do."""
    try:
        return read(ck / name)
    except Exception as exc:  # safetensors, torch and numpy raise their own error types
        raise _damaged_checkpoint(ck, name, file_problem(ck / name, exc)) from exc


_COUNTER_TYPES = {f.name: f.type for f in dataclasses.fields(TrainState)}


def _checkpoint_meta(path: Path) -> tuple[TrainState, int, tuple, dict]:
    """(counters, updates, python RNG state, numpy RNG state) of a checkpoint's ``state.json``; a
    malformed one raises ValueError / KeyError / TypeError."""
    meta = json.loads(path.read_text())
    if not isinstance(meta, dict):
        raise TypeError(f"expected a JSON object, got {type(meta).__name__}")
    counters = meta["counters"]
    if not isinstance(counters, dict):
        raise TypeError("'counters' is not a JSON object")
    for k, v in counters.items():
        want = _COUNTER_TYPES.get(k)
        if want is None:
            raise KeyError(f"unknown counter {k!r}")
        ok = {
            "int": isinstance(v, int) and not isinstance(v, bool) and v >= 0,
            "bool": isinstance(v, bool),
            "dict": isinstance(v, dict),
        }.get(str(want), True)
        if not ok:
            raise TypeError(f"counter {k!r} is {v!r}, expected a {want}")
    updates = meta["updates"]
    if not isinstance(updates, int) or isinstance(updates, bool) or updates < 0:
        raise TypeError(f"'updates' is {updates!r}, expected a count")
    rng = meta["rng"]
    if not isinstance(rng, dict) or not isinstance(rng["numpy"], dict):
        raise TypeError("'rng' holds no numpy generator state")
    py = rng["python"]
    py_state = (py[0], tuple(py[1]), py[2])
    return TrainState(**counters), updates, py_state, rng["numpy"]


def load_checkpoint(run: Path, learner: DQNLearner) -> TrainState:
    latest = run / "checkpoints" / "latest.json"
    if not latest.is_file():
        raise CheckpointError(
            f"--resume: {run}/checkpoints/latest.json is not a file: the run's checkpoints are damaged; "
            "delete the folder and start it again"
        )
    try:
        name = json.loads(latest.read_text())["checkpoint"]
        if not isinstance(name, str) or not name.strip():
            raise TypeError(f"'checkpoint' is {name!r}, expected a step folder name")
        ck = run / "checkpoints" / name
    except (OSError, ValueError, KeyError, TypeError) as exc:
        why = f"no key {exc} in {latest.name}" if isinstance(exc, KeyError) else exc
        raise CheckpointError(f"--resume: cannot read the latest checkpoint of {run}: {why}") from exc
    if not ck.is_dir():
        raise CheckpointError(
            f"--resume: {latest} names the checkpoint {name!r}, which is not a folder in {ck.parent}: "
            "write the name of one that is into it, or delete the run folder and start it again"
        )
    counters, updates, py_state, np_state = _checkpoint_part(ck, "state.json", _checkpoint_meta)
    net = _checkpoint_part(ck, "model.safetensors", learner.load_weights)
    if net.config != learner.net_config:
        raise CheckpointError(f"checkpoint {ck} has a different net config than the run's config.json")
    learner.q.load_state_dict(net.state_dict())
    _checkpoint_part(ck, "target.safetensors", lambda p: learner.target.load_state_dict(load_file(str(p))))

    def set_optimizer(path: Path) -> None:
        learner.optimizer.load_state_dict(torch.load(path, weights_only=True, map_location=learner.device))

    _checkpoint_part(ck, "optimizer.pt", set_optimizer)

    def set_torch_rng(path: Path) -> None:
        rng_t = load_file(str(path))
        torch.set_rng_state(rng_t["torch"])
        if "cuda" in rng_t and torch.cuda.is_available():
            torch.cuda.set_rng_state(rng_t["cuda"])

    _checkpoint_part(ck, "torch_rng.safetensors", set_torch_rng)
    learner.buffer = _checkpoint_part(ck, "replay.npz", type(learner.buffer).load)
    if (ck / "demos.npz").exists():
        learner.demos = _checkpoint_part(ck, "demos.npz", StateReplay.load)

    def set_rngs(_path: Path) -> None:
        random.setstate(py_state)
        learner.rng.bit_generator.state = np_state

    _checkpoint_part(ck, "state.json", set_rngs)
    learner.updates = updates
    return counters
