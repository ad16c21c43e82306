"""Damaged run folders: ``train --resume`` and ``imitate --resume`` on a damaged checkpoint, a shortened
``metrics.jsonl``, a learning curve of damaged lines and an ``--out`` that cannot be made each give one
clear frontier4d error or warning, never a traceback and never corrupted results."""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
import warnings
from pathlib import Path

import pytest
from test_dqn_learner import TINY, same_weights
from test_dqn_toyenv import MaxXEnv

from frontier4d.cli import main
from frontier4d.errors import CheckpointError, Frontier4DError, Frontier4DWarning
from frontier4d.learning.dagger import ImitateConfig
from frontier4d.learning.dqn import DQNConfig
from frontier4d.learning.imitate import imitate
from frontier4d.learning.training import train

ERR = re.compile(r"^frontier4d: error: (.*)$", re.M)
MAP = "generated:1:small"
CFG = DQNConfig(
    total_steps=30, learning_starts=6, batch_size=2, log_every=3, checkpoint_every=9, buffer_size=40
)


def one_error(capsys: pytest.CaptureFixture, argv: list[str], *needles: str) -> str:
    """Run ``frontier4d argv``: exit code 1 and one error line holding every needle, no traceback."""
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 1, err
    assert "Traceback" not in err, err
    lines = ERR.findall(err)
    assert len(lines) == 1, err
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


# ---- train --resume on a damaged checkpoint -------------------------------------------------------------


@pytest.fixture(scope="module")
def killed_run(tmp_path_factory) -> Path:
    """A run killed at step 20, its checkpoints step_00000009 and step_00000018 kept; its config.json
    names a map, so ``frontier4d train --resume`` accepts it."""
    run = tmp_path_factory.mktemp("train") / "run"
    train(MaxXEnv, run, net_config=TINY, config=CFG, seed=1, stop_at_step=20, run_info={"maps": [MAP]})
    assert json.loads((run / "checkpoints" / "latest.json").read_text())["checkpoint"] == "step_00000018"
    return run


def _copy(run: Path, tmp_path: Path) -> tuple[Path, Path]:
    out = tmp_path / "run"
    shutil.copytree(run, out)
    return out, out / "checkpoints" / "step_00000018"


DAMAGE = [
    ("optimizer.pt", b""),
    ("optimizer.pt", b"garbage"),
    ("optimizer.pt", None),  # deleted
    ("replay.npz", b""),
    ("replay.npz", b"PK garbage"),
    ("target.safetensors", b""),
    ("torch_rng.safetensors", b""),
    ("model.safetensors", b""),
    ("state.json", b"{}"),
    ("state.json", b"[]"),
    ("state.json", b"{bad"),
    ("state.json", b'{"counters": {"env_steps": "x"}, "updates": 0, "rng": {"python": [], "numpy": {}}}'),
    ("state.json", b'{"counters": {}, "updates": 0, "rng": {"python": [3, [1, 2], null], "numpy": {}}}'),
]


@pytest.mark.parametrize(("name", "data"), DAMAGE, ids=lambda v: v if isinstance(v, str) else repr(v)[:12])
def test_a_damaged_checkpoint_file_is_one_error_naming_it(killed_run, tmp_path, name, data) -> None:
    run, ck = _copy(killed_run, tmp_path)
    if data is None:
        (ck / name).unlink()
    else:
        (ck / name).write_bytes(data)
    with pytest.raises(CheckpointError) as info:
        train(MaxXEnv, run, net_config=TINY, config=CFG, resume=True)
    msg = str(info.value)
    assert f"{ck} is damaged: {name}" in msg
    assert "step_00000009" in msg and "latest.json" in msg  # what to do: resume from the one before
    assert "pickle" not in msg  # numpy's / torch's hints on loading a pickle unsafely do not apply
    assert not (run / "dgcnn.safetensors").exists()


def test_a_damaged_checkpoint_through_the_cli_and_the_advice_works(killed_run, tmp_path, capsys) -> None:
    run, ck = _copy(killed_run, tmp_path)
    (ck / "optimizer.pt").write_bytes(b"")
    one_error(capsys, ["train", "--out", str(run), "--resume", "--quiet"], "optimizer.pt", "step_00000009")
    # following the advice (drop the damaged folder, point latest.json at the one before) resumes the run
    # to the same weights as one never damaged
    shutil.rmtree(ck)
    (run / "checkpoints" / "latest.json").write_text(json.dumps({"checkpoint": "step_00000009"}))
    train(MaxXEnv, run, net_config=TINY, config=CFG, resume=True)
    full = tmp_path / "full"
    train(MaxXEnv, full, net_config=TINY, config=CFG, seed=1)
    assert same_weights(full / "dgcnn.safetensors", run / "dgcnn.safetensors")
    assert _untimed(run / "metrics.jsonl") == _untimed(full / "metrics.jsonl")


def test_a_damaged_only_checkpoint_says_to_start_again(tmp_path) -> None:
    run = tmp_path / "one"
    short = dataclasses.replace(CFG, total_steps=9, checkpoint_every=100)
    train(MaxXEnv, run, net_config=TINY, config=short, seed=1)  # one checkpoint, at the end
    (ck,) = [p for p in (run / "checkpoints").iterdir() if p.is_dir()]
    (ck / "replay.npz").write_bytes(b"")
    with pytest.raises(CheckpointError, match="keeps no earlier checkpoint: delete .* start the run again"):
        train(MaxXEnv, run, net_config=TINY, config=CFG, resume=True)


def test_latest_json_naming_a_missing_folder_is_one_error(killed_run, tmp_path) -> None:
    run, _ = _copy(killed_run, tmp_path)
    (run / "checkpoints" / "latest.json").write_text(json.dumps({"checkpoint": "step_00000099"}))
    with pytest.raises(CheckpointError, match="step_00000099.*not a folder"):
        train(MaxXEnv, run, net_config=TINY, config=CFG, resume=True)


@pytest.mark.parametrize("text", ["{bad", "[]", '{"seed": 0}'])
def test_a_damaged_run_config_is_one_error_from_the_api_too(killed_run, tmp_path, text) -> None:
    run, _ = _copy(killed_run, tmp_path)
    (run / "config.json").write_text(text)
    with pytest.raises(CheckpointError, match="config.json (is unreadable|is not a training run config)"):
        train(MaxXEnv, run, net_config=TINY, config=CFG, resume=True)


# ---- a metrics.jsonl shorter than the checkpoint recorded ---------------------------------------------


def _lines(path: Path) -> list[dict]:
    raw = path.read_bytes()
    assert b"\0" not in raw  # never padded
    return [json.loads(line) for line in raw.decode().splitlines()]


def _untimed(path: Path) -> list[dict]:
    """The records of a metrics file without their timings (which differ from run to run)."""
    return [{k: v for k, v in r.items() if not k.endswith("_per_s")} for r in _lines(path)]


@pytest.mark.parametrize("left", [b"", b'{"kind": "episode", "step": 3, "ret'], ids=["emptied", "torn"])
def test_resume_with_a_shortened_metrics_file_warns_and_appends(killed_run, tmp_path, left) -> None:
    run, _ = _copy(killed_run, tmp_path)
    (run / "metrics.jsonl").write_bytes(left)
    with pytest.warns(Frontier4DWarning) as caught:
        res = train(MaxXEnv, run, net_config=TINY, config=CFG, resume=True)
    said = [str(w.message) for w in caught if issubclass(w.category, Frontier4DWarning)]
    assert any(
        re.search(
            r"metrics.jsonl holds \d+ bytes, less than the \d+ bytes the checkpoint recorded .* appends", m
        )
        for m in said
    )
    assert any("skipped 1 damaged line" in m for m in said) == bool(left)  # the torn line, in the curve
    assert res["env_steps"] == 30 and not res["killed"]
    raw = (run / "metrics.jsonl").read_bytes()
    assert b"\0" not in raw
    lines = raw.decode().splitlines()
    if left:  # the torn line stays as it was, the new records start on lines of their own
        assert lines[0] == left.decode()
        lines = lines[1:]
    recs = [json.loads(line) for line in lines]
    assert recs and recs[0]["step"] > 18 and recs[-1]["step"] == 30
    assert (run / "learning_curve.png").is_file() and (run / "dgcnn.safetensors").is_file()


def test_resume_with_a_missing_metrics_file_warns_and_writes_a_new_one(killed_run, tmp_path) -> None:
    run, _ = _copy(killed_run, tmp_path)
    (run / "metrics.jsonl").unlink()
    with pytest.warns(Frontier4DWarning, match="metrics.jsonl is missing"):
        train(MaxXEnv, run, net_config=TINY, config=CFG, resume=True)
    assert _lines(run / "metrics.jsonl")[-1]["step"] == 30


def test_resume_cuts_a_longer_metrics_file_without_a_warning(killed_run, tmp_path) -> None:
    run, _ = _copy(killed_run, tmp_path)
    with open(run / "metrics.jsonl", "a") as fh:  # a line written after the checkpoint
        fh.write(json.dumps({"kind": "train", "step": 19}) + "\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error", Frontier4DWarning)
        train(MaxXEnv, run, net_config=TINY, config=CFG, resume=True)
    full = tmp_path / "full"
    train(MaxXEnv, full, net_config=TINY, config=CFG, seed=1)
    assert _untimed(run / "metrics.jsonl") == _untimed(full / "metrics.jsonl")


def test_learning_curves_skip_damaged_lines_with_one_warning(tmp_path) -> None:
    from frontier4d.viz.training import plot_imitation_curve, plot_learning_curve, read_metrics

    good = [
        {"kind": "train", "step": 3, "loss": 0.5, "mean_q": 0.1, "epsilon": 1.0},
        {"kind": "episode", "step": 3, "return": 1.0, "path_length_m": 2.0, "explored_ratio": 0.5},
    ]
    bad = ["\0" * 40 + json.dumps(good[0]), "[]", '{"kind": "episode", "step": 4}', "{torn", "\xff\xfe"]
    path = tmp_path / "metrics.jsonl"
    path.write_bytes(("\n".join([json.dumps(good[0]), *bad, json.dumps(good[1])]) + "\n").encode("latin-1"))
    with pytest.warns(Frontier4DWarning, match="skipped 5 damaged line") as rec:
        plot_learning_curve(path, tmp_path / "lc.png")
    assert len([w for w in rec if issubclass(w.category, Frontier4DWarning)]) == 1
    assert (tmp_path / "lc.png").is_file()
    with pytest.warns(Frontier4DWarning):
        assert read_metrics(path) == ([good[0]], [good[1]])
    im = tmp_path / "im.jsonl"
    rec_ok = {"iteration": 0, "agreement_before": None, "loss": 1.0, "episode_path_at_goal_m": [3.0, None]}
    im.write_text(json.dumps(rec_ok) + "\n{bad\n" + json.dumps({"iteration": 1}) + "\n")
    with pytest.warns(Frontier4DWarning, match="skipped 2 damaged line"):
        plot_imitation_curve(im, tmp_path / "im.png")
    assert (tmp_path / "im.png").is_file()


# ---- imitate --resume on a damaged run ----------------------------------------------------------------


@pytest.fixture(scope="module")
def imitation_run(tmp_path_factory) -> Path:
    """A finished one-iteration imitation run (a tiny net), to be extended with --set iterations=2."""
    import torch

    from frontier4d.nets import FrontierQNet, NetConfig
    from frontier4d.nets.weights import save_policy_weights

    d = tmp_path_factory.mktemp("imitate")
    torch.manual_seed(0)
    net = FrontierQNet(
        NetConfig(k=8, edge_widths=(8, 8, 8, 8), global_width=16, head_widths=(8,), voxel_size_m=0.25)
    )
    save_policy_weights(net, d / "init.safetensors")
    cfg = ImitateConfig(iterations=1, episodes_per_iter=1, epochs=1, batch_size=8, max_decisions=6)
    imitate(d / "run", ["generated:3"], d / "init.safetensors", cfg, seed=0, log=lambda s: None)
    assert json.loads((d / "run" / "progress.json").read_text()) == {"iterations_done": 1}
    return d / "run"


IMITATE_DAMAGE = [
    ("progress.json", b"{bad"),
    ("progress.json", b"[]"),
    ("progress.json", b"{}"),
    ("progress.json", b'{"iterations_done": -1}'),
    ("config.json", b"{bad"),
    ("config.json", b"[]"),
    ("config.json", b'{"kind": "imitate"}'),
    ("config.json", b'{"kind": "imitate", "config": {"nope": 1}, "seed": 0, "maps": [], "init_weights": ""}'),
    ("dataset.npz", b""),
    ("dataset.npz", None),
    ("dataset.npz", b"garbage"),
    ("optimizer.pt", b""),
    ("optimizer.pt", b"garbage"),
    ("dgcnn.safetensors", b""),
]


@pytest.mark.parametrize(
    ("name", "data"), IMITATE_DAMAGE, ids=lambda v: v if isinstance(v, str) else repr(v)[:12]
)
def test_imitate_resume_on_a_damaged_file_is_one_error_naming_it(
    imitation_run, tmp_path, capsys, name, data
) -> None:
    run = tmp_path / "run"
    shutil.copytree(imitation_run, run)
    if data is None:
        (run / name).unlink()
    else:
        (run / name).write_bytes(data)
    before = (run / "metrics.jsonl").read_text()
    argv = ["imitate", "--out", str(run), "--resume", "--set", "iterations=2"]
    assert one_error(capsys, argv, str(run / name)).startswith("--resume: ")  # not a bare OSError
    assert (run / "metrics.jsonl").read_text() == before  # nothing of the finished iteration is lost


def test_imitate_resume_on_a_damaged_staged_record_is_one_error(imitation_run, tmp_path, capsys) -> None:
    run = tmp_path / "run"
    shutil.copytree(imitation_run, run)
    (run / "next_iteration").mkdir()
    (run / "next_iteration" / "record.json").write_text("{bad")
    one_error(capsys, ["imitate", "--out", str(run), "--resume", "--set", "iterations=2"], "record.json")


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs a /proc file system")
def test_an_out_that_cannot_be_made_is_one_error(imitation_run, capsys) -> None:
    init = imitation_run / "init.safetensors"
    cfg = ImitateConfig(iterations=1, episodes_per_iter=1, epochs=1, batch_size=8, max_decisions=6)
    with pytest.raises(Frontier4DError, match="/proc/imx: cannot create the imitation run folder"):
        imitate("/proc/imx", ["generated:3"], init, cfg, log=lambda s: None)
    one_error(capsys, ["imitate", "--out", "/proc/imx", "--maps", MAP, "--set", "iterations=1"], "/proc/imx")
    with pytest.raises(Frontier4DError, match="/proc/imx: cannot create the run folder"):
        train(MaxXEnv, "/proc/imx", net_config=TINY, config=CFG)


# ---- train --resume with arguments that would change the run ----------------------------------------------


def test_resume_refuses_arguments_that_would_change_the_run(killed_run, tmp_path, capsys) -> None:
    run, _ = _copy(killed_run, tmp_path)
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file()}
    base = ["train", "--out", str(run), "--resume", "--quiet"]
    line = one_error(
        capsys,
        [*base, "--maps", "generated:2:small", "--seed", "5", "--config", "group", "--set", "lr=0.1"],
        "--maps (it trains on its 1 saved maps)",
        "--config group (it is a --config default run)",
        "--seed 5 (its seed is 1)",
        "--set lr",
        "start a new run in another --out",
    )
    assert "total_steps" not in line
    one_error(capsys, [*base, "--init-weights", str(run / "dgcnn.safetensors")], "--init-weights")
    assert {p: p.read_bytes() for p in run.rglob("*") if p.is_file()} == before  # nothing written
    # the values it was started with are no change
    import argparse

    from frontier4d.cli.train import check_resume_arguments

    saved = json.loads((run / "config.json").read_text())
    sets = ["total_steps=99", f"learning_starts={CFG.learning_starts}", f"batch_size={CFG.batch_size}"]
    same = argparse.Namespace(out=run, maps=[MAP], config="default", seed=1, set=sets, init_weights=None)
    check_resume_arguments(same, saved, [MAP])  # the command it was started with, plus --resume
    other = argparse.Namespace(**{**vars(same), "set": [f"learning_starts={CFG.learning_starts + 1}"]})
    with pytest.raises(Frontier4DError, match="--set learning_starts"):
        check_resume_arguments(other, saved, [MAP])
