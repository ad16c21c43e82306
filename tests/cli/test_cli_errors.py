"""Every user-facing bad input gives one ``frontier4d: error: ...`` line, a non-zero exit and no traceback.

Each case runs ``frontier4d.cli.main(argv)`` in-process on tiny files made under ``tmp_path``; the
expected words (a file name, the problem) must appear in that one error line.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

from frontier4d import cli

ERR = re.compile(r"^frontier4d: error: (.*)$", re.M)


def run_cli(capsys: pytest.CaptureFixture, argv: list[str]) -> tuple[int, str]:
    """(exit code, stderr) of ``frontier4d argv``; argparse"s SystemExit becomes its code."""
    try:
        rc = cli.main(argv)
    except SystemExit as exc:  # argparse usage errors
        rc = exc.code
    return rc, capsys.readouterr().err


def assert_one_error(rc: int, err: str, *needles: str) -> str:
    assert rc not in (0, None), f"exit code {rc}, stderr: {err}"
    assert "Traceback" not in err, err
    lines = ERR.findall(err)
    assert len(lines) == 1, f"expected one error line, got: {err!r}"
    for n in needles:
        assert n in lines[0], f"{n!r} not in error line {lines[0]!r}"
    return lines[0]


@pytest.fixture(scope="module")
def d(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder of bad (and a few good) inputs."""
    from PIL import Image

    d = tmp_path_factory.mktemp("bad_inputs")
    (d / "bad.json").write_text("{not json")
    (d / "noverts.json").write_text('{"id": 1}')
    (d / "bad.yaml").write_text("image: [unclosed\n")
    (d / "noimg.yaml").write_text("image: nothere.pgm\nresolution: 0.05\n")
    room = np.full((40, 40), 255, np.uint8)
    room[[0, -1], :] = 0
    room[:, [0, -1]] = 0
    Image.fromarray(room).save(d / "room.pgm")
    Image.fromarray(room).save(d / "room.png")
    (d / "negres.yaml").write_text("image: room.pgm\nresolution: -0.05\n")
    (d / "zerores.yaml").write_text("image: room.pgm\nresolution: 0\n")
    raw = (d / "room.png").read_bytes()
    (d / "trunc.png").write_bytes(raw[: len(raw) // 2])
    Image.fromarray(np.zeros((40, 40), np.uint8)).save(d / "black.png")
    np.save(d / "allwall.npy", np.ones((20, 20), np.uint8))
    slit = np.ones((20, 20), np.uint8)
    slit[10, 2:18] = 0  # one cell wide: free space, but the 0.15 m robot disc fits nowhere
    np.save(d / "slit.npy", slit)
    (d / "adir").mkdir()
    (d / "file.txt").write_text("not a folder\n")
    (d / "random.bin").write_bytes(np.random.default_rng(0).bytes(256))
    (d / "list.txt").write_text("# maps\ngenerated:1:small\nnothere.npy\n")
    (d / "comments.txt").write_text("# no map here\n\n")
    _checkpoints(d)
    _train_runs(d)
    _eval_folders(d)
    return d


def _checkpoints(d: Path) -> None:
    import torch
    from safetensors.torch import save_file

    from frontier4d.nets import get_net_config
    from frontier4d.nets.weights import WEIGHTS_FORMAT

    sidecar = json.dumps({"format": WEIGHTS_FORMAT, "net_config": get_net_config("default").to_dict()})
    g = torch.Generator().manual_seed(0)
    # a valid safetensors file + a valid sidecar, but random tensors of another architecture
    save_file({"w": torch.randn(3, 3, generator=g)}, str(d / "wrong.safetensors"))
    (d / "wrong.json").write_text(sidecar)
    # random bytes named .safetensors, with a valid sidecar
    (d / "noise.safetensors").write_bytes(np.random.default_rng(1).bytes(256))
    (d / "noise.json").write_text(sidecar)
    # weights without a sidecar, and with a malformed one
    save_file({"w": torch.zeros(1)}, str(d / "lonely.safetensors"))
    save_file({"w": torch.zeros(1)}, str(d / "badside.safetensors"))
    (d / "badside.json").write_text("{oops")
    # sidecars that parse but do not describe a net
    for name, side in {
        "side_list": [1],
        "side_null": {"format": WEIGHTS_FORMAT, "net_config": None},
        "side_k_str": {"format": WEIGHTS_FORMAT, "net_config": {"k": "x"}},
        "side_widths_str": {"format": WEIGHTS_FORMAT, "net_config": {"edge_widths": "ab"}},
    }.items():
        save_file({"w": torch.zeros(1)}, str(d / f"{name}.safetensors"))
        (d / f"{name}.json").write_text(json.dumps(side))


def _train_runs(d: Path) -> None:
    (d / "norun").mkdir()
    (d / "weightrun").mkdir()  # a run of another algorithm
    (d / "weightrun" / "config.json").write_text(
        json.dumps({"algo": "weight", "net_config": {}, "dqn_config": {}, "seed": 0, "maps": ["generated:0"]})
    )
    (d / "brokenrun").mkdir()
    (d / "brokenrun" / "config.json").write_text("{oops")
    (d / "partrun").mkdir()  # a config.json missing the fields a resume needs
    (d / "partrun" / "config.json").write_text('{"algo": "dgcnn"}')
    (d / "fresh").mkdir()  # a valid config, no checkpoint written yet
    (d / "fresh" / "config.json").write_text(
        json.dumps(
            {"algo": "dgcnn", "net_config": {}, "dqn_config": {}, "seed": 0, "maps": ["generated:0:small"]}
        )
    )
    (d / "fresh_init").mkdir()  # the same, started from weights that are not in the folder
    (d / "fresh_init" / "config.json").write_text(
        json.dumps({**json.loads((d / "fresh" / "config.json").read_text()), "init_weights": "w.safetensors"})
    )


def _episode_row(**over) -> dict:
    from frontier4d.evaluation.records import COLUMNS

    row = {c: "" for c in COLUMNS}
    row.update(map="m", policy="greedy", trial="0", seed="0", start_x_m="1.0", start_y_m="1.0")
    row.update(start_theta_rad="0.0", success="1", path_length_m="5.0", explored_ratio="0.96")
    row.update(decisions="3", steps="9", collisions="0", wall_s="0.1", total_path_m="5.0")
    row.update(termination="goal", **over)
    return row


def _write_episodes(folder: Path, rows: list[dict]) -> None:
    from frontier4d.evaluation.records import COLUMNS

    folder.mkdir()
    lines = [",".join(COLUMNS)] + [",".join(r[c] for c in COLUMNS) for r in rows]
    (folder / "episodes.csv").write_text("\n".join(lines) + "\n")


def _eval_folders(d: Path) -> None:
    """Evaluation folders with a damaged episodes.csv, run.json or trace."""
    _write_episodes(d / "ev_header_only", [])
    _write_episodes(d / "ev_bad_cells", [_episode_row(trial="abc"), _episode_row(path_length_m="xyz")])
    (d / "ev_binary").mkdir()
    (d / "ev_binary" / "episodes.csv").write_bytes(b"\x93\xff\x00garbage\n")
    (d / "ev_csv_dir").mkdir()
    (d / "ev_csv_dir" / "episodes.csv").mkdir()
    _write_episodes(d / "ev_run_list", [_episode_row()])
    (d / "ev_run_list" / "run.json").write_text("[1]")
    _write_episodes(d / "ev_bad_trace", [_episode_row()])
    _write_episodes(d / "ev_no_run", [_episode_row()])  # rows, but no run.json saying how they were run
    (d / "ev_bad_trace" / "traces").mkdir()
    (d / "ev_bad_trace" / "traces" / "m__greedy__0.npz").write_bytes(b"junk")
    (d / "or_list").mkdir()  # an oracle folder whose oracle.json is not a record
    (d / "or_list" / "oracle.json").write_text("[1]")
    for name, latest in (("ck_list", "[1]"), ("ck_nokey", "{}")):  # checkpoint folders, bad latest.json
        (d / name / "checkpoints").mkdir(parents=True)
        (d / name / "checkpoints" / "latest.json").write_text(latest)
    (d / "ck_nokey" / "config.json").write_text((d / "fresh" / "config.json").read_text())


G = "generated:0:small"
EV = ["--policies", "greedy", "--trials", "1", "--no-progress", "--no-figures"]

# (id, argv ($G: a small generated map, $EV: evaluate options, {d}: the inputs folder), words the
# one error line must contain)
CASES: list[tuple[str, str, list[str]]] = [
    # ---- maps info: every loader problem
    ("missing-file", "maps info {d}/missing.json", ["missing.json", "not found"]),
    ("dir-as-map", "maps info {d}/adir", ["adir", "folder"]),
    ("bad-json", "maps info {d}/bad.json", ["bad.json", "invalid JSON"]),
    ("json-no-verts", "maps info {d}/noverts.json", ["noverts.json", "verts"]),
    ("bad-yaml", "maps info {d}/bad.yaml", ["bad.yaml", "invalid YAML"]),
    ("yaml-image-missing", "maps info {d}/noimg.yaml", ["noimg.yaml", "nothere.pgm", "not found"]),
    ("yaml-negative-res", "maps info {d}/negres.yaml", ["negres.yaml", "resolution", "-0.05"]),
    ("yaml-zero-res", "maps info {d}/zerores.yaml", ["zerores.yaml", "resolution"]),
    ("truncated-png", "maps info {d}/trunc.png --kind image", ["trunc.png", "truncated"]),
    ("truncated-png-infer", "maps info {d}/trunc.png", ["trunc.png", "unreadable"]),
    ("image-no-free", "maps info {d}/black.png --kind image", ["black.png", "no free space"]),
    ("npy-no-free", "maps info {d}/allwall.npy", ["allwall.npy", "no free space"]),
    (
        "neg-resolution-arg",
        "maps info {d}/room.png --kind image --resolution-m -1",
        ["room.png", "resolution"],
    ),
    ("zero-meter2pixel", "maps info {d}/room.png --kind image --meter2pixel 0", ["meter2pixel"]),
    ("unknown-kind", "maps info {d}/room.png --kind nope", ["--kind", "nope"]),
    ("unknown-extension", "maps info {d}/file.txt", ["file.txt", "unknown map file type"]),
    ("image-kind-undecidable", "maps info {d}/room.png", ["room.png", "--kind"]),
    ("generated-bad-seed", "maps info generated:abc", ["generated:abc", "SEED"]),
    ("generated-bad-size", "maps info generated:0:bogus", ["bogus"]),
    ("generated-too-small", "maps info generated:0:5x5", ["5x5", "too small"]),
    ("generated-no-seed", "maps info generated", ["seed"]),
    ("png-as-npy", "maps info {d}/room.png --kind npy", ["room.png", "not a .npy file"]),
    ("png-as-json", "maps info {d}/room.png --kind houseexpo-json", ["room.png", "not a text file"]),
    ("png-as-yaml", "maps info {d}/room.png --kind ros", ["room.png", "not a text file"]),
    ("yaml-as-image", "maps info {d}/bad.yaml --kind image", ["bad.yaml", "unreadable image"]),
    ("file-as-kth", "maps info {d}/room.png --kind kth", ["occ_map.png", "not found"]),
    (
        "list-missing-entry",
        "evaluate --maps {d}/list.txt $EV --out {d}/ev",
        ["nothere.npy", "list.txt, line 3"],
    ),
    ("list-missing", "evaluate --maps {d}/nolist.txt $EV --out {d}/ev", ["nolist.txt", "not found"]),
    ("seed-not-int", "maps info $G --seed abc", ["--seed", "abc"]),
    # ---- maps export / show: outputs
    ("export-not-npy", "maps export $G --out {d}/x.png", ["x.png", ".npy"]),
    ("export-to-dir", "maps export $G --out {d}/adir", ["adir", ".npy"]),
    ("export-under-file", "maps export $G --out {d}/file.txt/x.npy", ["x.npy", "file.txt"]),
    ("export-missing-map", "maps export {d}/missing.json --out {d}/o.npy", ["missing.json"]),
    ("show-to-dir", "maps show $G --out {d}/adir", ["adir", "folder"]),
    ("show-under-file", "maps show $G --out {d}/file.txt/x.png", ["x.png", "file.txt"]),
    ("show-bad-format", "maps show $G --out {d}/x.nope", ["x.nope", "not supported"]),
    ("show-missing-out", "maps show $G", ["--out"]),
    # ---- demo
    ("demo-missing-map", "demo --map {d}/missing.json --out {d}/demo1", ["missing.json"]),
    ("demo-no-free", "demo --map {d}/allwall.npy --out {d}/demo1", ["allwall.npy", "free"]),
    ("demo-disc-fits-nowhere", "demo --map {d}/slit.npy --out {d}/demo1", ["slit.npy", "disc"]),
    ("demo-unknown-policy", "demo --map $G --policy nope --out {d}/demo1", ["nope"]),
    ("demo-out-is-file", "demo --map $G --out {d}/file.txt", ["file.txt", "not a folder"]),
    ("demo-out-under-file", "demo --map $G --out {d}/file.txt/sub", ["file.txt/sub", "cannot"]),
    ("demo-seed-abc", "demo --seed abc", ["--seed", "abc"]),
    # ---- evaluate
    ("eval-trials-0", "evaluate --maps $G $EV --trials 0 --out {d}/ev", ["trials", "0"]),
    ("eval-trials-neg", "evaluate --maps $G $EV --trials -1 --out {d}/ev", ["trials", "-1"]),
    ("eval-trials-abc", "evaluate --maps $G $EV --trials abc --out {d}/ev", ["--trials"]),
    (
        "eval-trials-huge",
        "evaluate --maps $G $EV --trials 99999999999999999999 --out {d}/ev",
        ["trials must be at most 100000"],
    ),
    ("eval-workers-0", "evaluate --maps $G $EV --workers 0 --out {d}/ev", ["workers"]),
    ("eval-seed-abc", "evaluate --maps $G $EV --seed abc --out {d}/ev", ["--seed"]),
    ("eval-max-decisions-0", "evaluate --maps $G $EV --max-decisions 0 --out {d}/ev", ["--max-decisions"]),
    (
        "eval-unknown-policy",
        "evaluate --maps $G $EV --policies nope --out {d}/ev",
        ["unknown policy", "nope"],
    ),
    ("eval-missing-map", "evaluate --maps {d}/missing.json $EV --out {d}/ev", ["missing.json"]),
    ("eval-empty-map-dir", "evaluate --maps {d}/adir $EV --out {d}/ev", ["adir", "no map"]),
    ("eval-disc-fits-nowhere", "evaluate --maps {d}/slit.npy $EV --out {d}/ev", ["slit.npy"]),
    ("eval-out-is-file", "evaluate --maps $G $EV --out {d}/file.txt", ["file.txt", "not a folder"]),
    ("eval-out-under-file", "evaluate --maps $G $EV --out {d}/file.txt/ev", ["file.txt/ev"]),
    (
        "eval-ckpt-missing",
        "evaluate --maps $G $EV --policies dgcnn --checkpoint {d}/missing.safetensors --out {d}/ev",
        ["missing.safetensors", "not exist"],
    ),
    (
        "eval-ckpt-random-file",
        "evaluate --maps $G $EV --policies dgcnn --checkpoint {d}/random.bin --out {d}/ev",
        ["random.bin"],
    ),
    (
        "eval-ckpt-noise",
        "evaluate --maps $G $EV --policies dgcnn --checkpoint {d}/noise.safetensors --out {d}/ev",
        ["noise.safetensors", "not a readable"],
    ),
    (
        "eval-ckpt-wrong-arch",
        "evaluate --maps $G $EV --policies dgcnn --checkpoint {d}/wrong.safetensors --out {d}/ev",
        ["wrong.safetensors", "architecture"],
    ),
    (
        "eval-ckpt-no-sidecar",
        "evaluate --maps $G $EV --policies dgcnn --checkpoint {d}/lonely.safetensors --out {d}/ev",
        ["lonely.safetensors", "sidecar"],
    ),
    (
        "eval-ckpt-bad-sidecar",
        "evaluate --maps $G $EV --policies dgcnn --checkpoint {d}/badside.safetensors --out {d}/ev",
        ["badside.json"],
    ),
    *[
        (
            f"eval-ckpt-{name}",
            f"evaluate --maps $G $EV --policies dgcnn --checkpoint {{d}}/{name}.safetensors --out {{d}}/ev",
            [f"{name}.json", needle],
        )
        for name, needle in (
            ("side_list", "not a sidecar"),
            ("side_null", "NetConfig must be a JSON object"),
            ("side_k_str", "NetConfig.k must be an int, got 'x'"),
            ("side_widths_str", "NetConfig.edge_widths must be a list of integers, got 'ab'"),
        )
    ],
    (
        "eval-ckpt-wrong-algo",
        "evaluate --maps $G $EV --policies weight --checkpoint {d}/wrong.safetensors --out {d}/ev",
        ["wrong.safetensors", "format"],
    ),
    (
        "eval-ckpt-empty-dir",
        "evaluate --maps $G $EV --policies dgcnn --checkpoint {d}/adir --out {d}/ev",
        ["adir", "no dgcnn weights"],
    ),
    (
        "eval-ckpt-for-greedy",
        "evaluate --maps $G $EV --checkpoint {d}/wrong.safetensors --out {d}/ev",
        ["--checkpoint", "greedy"],
    ),
    ("eval-ckpt-unknown-policy", "evaluate --maps $G $EV --checkpoint nope={d}/adir --out {d}/ev", ["nope"]),
    # ---- evaluate-report / oracle / oracle-ratio
    ("report-missing-dir", "evaluate-report {d}/nothere", ["nothere", "does not exist"]),
    ("report-file", "evaluate-report {d}/file.txt", ["file.txt", "not a folder"]),
    ("report-empty-dir", "evaluate-report {d}/adir", ["episodes.csv", "no episodes"]),
    ("compare-missing", "compare {d}/nothere --policies greedy", ["nothere", "episodes CSV"]),
    ("compare-not-episodes", "compare {d}/file.txt --policies greedy", ["file.txt", "episodes"]),
    ("compare-no-policy", "compare {d}/adir --policies greedy", ["adir", "episodes CSV"]),
    ("oracle-trials-0", "oracle --maps $G --trials 0 --out {d}/or --no-progress", ["trials"]),
    ("oracle-workers-0", "oracle --maps $G --trials 1 --workers 0 --out {d}/or", ["workers"]),
    ("oracle-coverage", "oracle --maps $G --trials 1 --coverage 1.5 --out {d}/or", ["coverage"]),
    ("oracle-spacing", "oracle --maps $G --trials 1 --spacing -1 --out {d}/or", ["spacing"]),
    ("oracle-missing-map", "oracle --maps {d}/missing.json --trials 1 --out {d}/or", ["missing.json"]),
    ("oracle-out-is-file", "oracle --maps $G --trials 1 --out {d}/file.txt", ["file.txt"]),
    (
        "oracle-bad-eval",
        "oracle --maps $G --trials 1 --out {d}/or --eval {d}/nothere",
        ["nothere", "does not exist"],
    ),
    (
        "oracle-eval-empty",
        "oracle --maps $G --trials 1 --out {d}/or --eval {d}/adir",
        ["adir", "episodes.csv"],
    ),
    ("ratio-missing", "oracle-ratio {d}/nothere {d}/adir", ["nothere", "does not exist"]),
    ("ratio-file", "oracle-ratio {d}/adir {d}/file.txt", ["file.txt", "not a folder"]),
    ("ratio-no-args", "oracle-ratio", ["required"]),
    # ---- scalability / reproduce / bench
    ("scal-size-abc", "scalability --sizes abc --out {d}/sc", ["abc"]),
    ("scal-size-small", "scalability --sizes 8 --out {d}/sc", ["8", "too small"]),
    ("scal-episodes-0", "scalability --sizes 64 --episodes 0 --out {d}/sc", ["episodes"]),
    ("scal-unknown-policy", "scalability --sizes 64 --policy nope --out {d}/sc", ["nope"]),
    (
        "scal-wrong-ckpt",
        "scalability --sizes 64 --policy dgcnn --checkpoint {d}/wrong.safetensors --out {d}/sc",
        ["wrong.safetensors", "architecture"],
    ),
    ("scal-out-is-file", "scalability --sizes 64 --out {d}/file.txt", ["file.txt", "not a folder"]),
    ("scal-out-under-file", "scalability --sizes 64 --out {d}/file.txt/sc", ["file.txt/sc"]),
    ("repro-workers-0", "reproduce --out {d}/rp --workers 0", ["workers"]),
    (
        "repro-unknown-policy",
        "reproduce --out {d}/rp --quick --no-progress --maps-override $G --policies nope",
        ["nope"],
    ),
    (
        "repro-out-is-file",
        "reproduce --out {d}/file.txt --quick --no-progress --maps-override $G --policies greedy",
        ["file.txt", "not a folder"],
    ),
    (
        "repro-missing-map",
        "reproduce --out {d}/rp --quick --no-progress --maps-override {d}/missing.json --policies greedy",
        ["missing.json"],
    ),
    ("bench-unknown", "bench nope", ["nope"]),
    ("bench-bad-flag", "bench sim --frobnicate", ["--frobnicate"]),
    ("unknown-command", "frobnicate", ["frobnicate"]),
    # ---- train
    ("train-resume-no-run", "train --out {d}/norun --resume", ["norun", "no config.json"]),
    (
        "train-resume-no-checkpoint",
        "train --out {d}/fresh_init --resume",
        ["fresh_init", "no checkpoint", "w.safetensors", "--init-weights"],
    ),
    ("train-resume-other-algo", "train --out {d}/weightrun --resume", ["weightrun", "--algo weight"]),
    ("train-resume-broken-config", "train --out {d}/brokenrun --resume", ["config.json", "unreadable"]),
    ("train-resume-partial-config", "train --out {d}/partrun --resume", ["config.json", "net_config"]),
    ("train-resume-file", "train --out {d}/file.txt --resume", ["file.txt", "not a folder"]),
    ("train-out-holds-run", "train --out {d}/weightrun --maps $G", ["weightrun", "already holds"]),
    ("train-out-is-file", "train --out {d}/file.txt --maps $G", ["file.txt", "not a folder"]),
    ("train-out-under-file", "train --out {d}/file.txt/run --maps $G", ["file.txt", "not a folder"]),
    ("train-steps-0", "train --out {d}/tr --maps $G --total-steps 0", ["--total-steps"]),
    ("train-steps-abc", "train --out {d}/tr --total-steps abc", ["--total-steps"]),
    ("train-seed-abc", "train --out {d}/tr --seed abc", ["--seed"]),
    ("train-set-unknown", "train --out {d}/tr --maps $G --set nope=1", ["nope"]),
    ("train-set-malformed", "train --out {d}/tr --maps $G --set batch_size", ["FIELD=VALUE"]),
    ("train-set-invalid", "train --out {d}/tr --maps $G --set batch_size=0", ["batch_size"]),
    ("train-bad-device", "train --out {d}/tr --maps $G --device tpu", ["device", "tpu"]),
    ("train-missing-map", "train --out {d}/tr --maps {d}/missing.json", ["missing.json"]),
    ("train-no-free-map", "train --out {d}/tr --maps {d}/allwall.npy", ["allwall.npy"]),
    ("train-disc-fits-nowhere", "train --out {d}/tr --maps {d}/slit.npy", ["slit.npy", "disc"]),
    ("train-unknown-algo", "train --out {d}/tr --algo nope", ["--algo"]),
    # ---- found by the bad-input sweep (each a traceback, a misleading line or a wrong exit 0 before)
    (
        "eval-list-of-comments",
        "evaluate --maps {d}/comments.txt $EV --out {d}/ev",
        ["comments.txt", "no map"],
    ),
    ("eval-out-run-json-list", "evaluate --maps $G $EV --out {d}/ev_run_list", ["run.json", "not the run"]),
    ("eval-out-no-run-json", "evaluate --maps $G $EV --out {d}/ev_no_run", ["episodes.csv", "no run.json"]),
    ("eval-out-binary-csv", "evaluate --maps $G $EV --out {d}/ev_binary", ["episodes.csv", "UTF-8"]),
    ("eval-out-csv-is-dir", "evaluate --maps $G $EV --out {d}/ev_csv_dir", ["episodes.csv", "folder"]),
    (
        "eval-option-greedy",
        "evaluate --maps $G $EV --option greedy.x=1 --out {d}/ev",
        ["greedy", "no option"],
    ),
    (
        "eval-ckpt-for-greedy-named",
        "evaluate --maps $G $EV --checkpoint greedy={d}/wrong.safetensors --out {d}/ev",
        ["greedy", "takes no checkpoint"],
    ),
    (
        "eval-ckpt-empty-named",
        "evaluate --maps $G $EV --policies dgcnn --checkpoint dgcnn= --out {d}/ev",
        ["empty"],
    ),
    (
        "eval-ckpt-latest-list",
        "evaluate --maps $G $EV --policies dgcnn --checkpoint {d}/ck_list --out {d}/ev",
        ["latest.json", "unreadable"],
    ),
    (
        "report-header-only",
        "evaluate-report {d}/ev_header_only --no-figures",
        ["episodes.csv", "no episodes"],
    ),
    ("report-bad-cells", "evaluate-report {d}/ev_bad_cells --no-figures", ["no episodes"]),
    ("report-binary-csv", "evaluate-report {d}/ev_binary", ["episodes.csv", "UTF-8"]),
    ("report-csv-is-dir", "evaluate-report {d}/ev_csv_dir", ["episodes.csv", "folder"]),
    ("report-run-json-list", "evaluate-report {d}/ev_run_list", ["run.json", "unreadable"]),
    ("compare-bad-cells", "compare {d}/ev_bad_cells --policies greedy", ["no episode rows"]),
    ("compare-binary-csv", "compare {d}/ev_binary --policies greedy", ["episodes.csv", "UTF-8"]),
    ("ratio-binary-csv", "oracle-ratio {d}/ev_binary {d}/adir", ["episodes.csv", "UTF-8"]),
    ("ratio-csv-is-dir", "oracle-ratio {d}/ev_csv_dir {d}/adir", ["episodes.csv", "folder"]),
    ("oracle-eval-binary", "oracle --maps $G --trials 1 --out {d}/or --eval {d}/ev_binary", ["UTF-8"]),
    ("oracle-json-list", "oracle --maps $G --trials 1 --out {d}/or_list", ["oracle.json", "not the record"]),
    (
        "scal-ckpt-for-greedy",
        "scalability --sizes 64 --checkpoint {d}/wrong.safetensors --out {d}/sc",
        ["greedy"],
    ),
    ("demo-seed-neg", "demo --map $G --seed -1 --out {d}/demo1", ["--seed", "-1"]),
    ("train-seed-neg", "train --out {d}/tr --maps $G --seed -1 --quiet", ["--seed", "-1"]),
    ("train-set-not-int", "train --out {d}/tr --maps $G --set batch_size=abc", ["batch_size", "integer"]),
    (
        "train-set-float-for-int",
        "train --out {d}/tr --maps $G --set batch_size=1.5 --total-steps 1",
        ["batch_size", "integer"],
    ),
    (
        "train-set-int-for-bool",
        "train --out {d}/tr --maps $G --set paper_updates=3 --total-steps 1",
        ["paper_updates", "true"],
    ),
    (
        "train-set-not-number",
        "train --out {d}/tr --maps $G --set learning_rate=x",
        ["learning_rate", "number"],
    ),
    ("train-init-weights-dir", "train --out {d}/tr --maps $G --init-weights {d}/adir", ["adir", "folder"]),
    ("train-resume-latest-nokey", "train --out {d}/ck_nokey --resume", ["latest.json", "'checkpoint'"]),
    ("imitate-seed-neg", "imitate --out {d}/im --maps $G --seed -1", ["--seed", "-1"]),
    ("imitate-set-not-int", "imitate --out {d}/im --maps $G --set iterations=abc", ["iterations", "integer"]),
    ("imitate-set-not-dict", "imitate --out {d}/im --maps $G --set tour=5", ["tour", "JSON object"]),
    (
        "imitate-tour-unknown-field",
        'imitate --out {d}/imx --maps $G --set tour={"bogus":1}',
        ["unknown TourConfig field", "bogus"],
    ),
    ("imitate-out-is-file", "imitate --out {d}/file.txt --maps $G", ["file.txt", "not a folder"]),
    ("imitate-out-under-file", "imitate --out {d}/file.txt/im --maps $G", ["file.txt", "not a folder"]),
]


@pytest.mark.parametrize(("argv", "needles"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_gives_one_error_line(d: Path, capsys, argv: str, needles: list[str]) -> None:
    argv = argv.replace("$EV", " ".join(EV)).replace("$G", G).replace("{d}", str(d)).split()
    rc, err = run_cli(capsys, argv)
    assert_one_error(rc, err, *(n.replace("{d}", str(d)) for n in needles))


def test_failed_train_start_writes_no_run(d: Path, capsys) -> None:
    """A bad map or device fails before config.json is written, so the same --out can be retried."""
    out = d / "retry"
    for extra in (["--maps", str(d / "slit.npy")], ["--maps", G, "--device", "tpu"]):
        rc, err = run_cli(capsys, ["train", "--out", str(out), "--quiet", *extra])
        assert_one_error(rc, err)
        assert not (out / "config.json").exists()


def test_failed_demo_and_eval_write_nothing(d: Path, capsys) -> None:
    """Inputs are checked before any output folder is made."""
    for argv in (
        ["demo", "--map", str(d / "missing.json"), "--out", str(d / "demo_nothing")],
        ["demo", "--map", G, "--policy", "nope", "--out", str(d / "demo_nothing")],
        ["evaluate", "--maps", str(d / "bad.json"), *EV, "--out", str(d / "eval_nothing")],
    ):
        assert_one_error(*run_cli(capsys, argv))
    assert not (d / "demo_nothing").exists() and not (d / "eval_nothing").exists()


def test_show_without_suffix_reports_the_file_written(tmp_path: Path, capsys) -> None:
    rc = cli.main(["maps", "show", G, "--out", str(tmp_path / "plain")])
    assert rc == 0
    assert (tmp_path / "plain.png").is_file()
    assert capsys.readouterr().out.strip().endswith("plain.png")


def test_evaluate_refuses_a_folder_of_another_run(tmp_path: Path, capsys) -> None:
    """An --out holding a run with other settings is refused and its episodes are kept."""
    out = tmp_path / "ev"
    rc, _ = run_cli(capsys, ["evaluate", "--maps", G, *EV, "--seed", "0", "--out", str(out)])
    assert rc == 0
    before = (out / "episodes.csv").read_bytes()
    rc, err = run_cli(capsys, ["evaluate", "--maps", G, *EV, "--seed", "1", "--out", str(out)])
    assert_one_error(rc, err, str(out))
    assert (out / "episodes.csv").read_bytes() == before


def test_ctrl_c_is_one_line_without_traceback(monkeypatch, capsys, tmp_path: Path) -> None:
    import frontier4d.cli.maps as maps_cli

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(maps_cli, "load_map", interrupted)
    rc, err = run_cli(capsys, ["maps", "info", G])
    assert rc == 130
    assert "Traceback" not in err
    assert [ln for ln in err.splitlines() if ln.strip()] == ["frontier4d: interrupted"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write to read-only folders")
def test_unwritable_output_folder(tmp_path: Path, capsys) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        for argv in (
            ["demo", "--map", G, "--out", str(ro / "demo")],
            ["maps", "export", G, "--out", str(ro / "m.npy")],
            ["scalability", "--sizes", "64", "--out", str(ro / "sc")],
        ):
            assert_one_error(*run_cli(capsys, argv), str(ro))
    finally:
        ro.chmod(0o700)


@pytest.mark.parametrize(
    "argv",
    [
        ["evaluate", "--maps", G, *EV, "--out", ""],
        ["oracle", "--maps", G, "--trials", "1", "--out", " "],
        ["demo", "--map", G, "--out", ""],
        ["scalability", "--sizes", "64", "--out", ""],
        ["reproduce", "--quick", "--no-progress", "--maps-override", G, "--policies", "greedy", "--out", ""],
        ["train", "--maps", G, "--total-steps", "1", "--quiet", "--out", ""],
        ["imitate", "--maps", G, "--set", "iterations=1", "--set", "episodes_per_iter=1", "--out", ""],
        ["evaluate-report", ""],
        ["compare", "", "--policies", "greedy"],
        ["oracle-ratio", "", ""],
    ],
    ids=lambda a: a[0],
)
def test_empty_path_is_a_usage_error(tmp_path: Path, capsys, monkeypatch, argv: list[str]) -> None:
    """An empty path (an unset shell variable) is refused, not taken as the current folder."""
    monkeypatch.chdir(tmp_path)
    rc, err = run_cli(capsys, argv)
    assert rc == 2
    assert_one_error(rc, err, "empty path")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("flag", "value"), [("--checkpoint", ""), ("--policy", "")])
def test_empty_checkpoint_or_policy_is_refused(d: Path, capsys, flag: str, value: str) -> None:
    cmd = "evaluate" if flag == "--checkpoint" else "demo"
    if cmd == "evaluate":
        argv = ["evaluate", "--maps", G, *EV, "--policies", "dgcnn", flag, value, "--out", str(d / "ev")]
    else:
        argv = ["demo", "--map", G, flag, value, "--out", str(d / "demo1")]
    assert_one_error(*run_cli(capsys, argv), "''")


def test_foreign_episodes_file_is_kept(tmp_path: Path, capsys) -> None:
    """An --out whose episodes.csv is some other one-line file is refused, and the file left whole (it
    was cut to nothing as a "torn line", then overwritten)."""
    out = tmp_path / "ev"
    out.mkdir()
    (out / "episodes.csv").write_bytes(b"precious,data,without,newline")
    assert_one_error(*run_cli(capsys, ["evaluate", "--maps", G, *EV, "--out", str(out)]), "episodes.csv")
    assert (out / "episodes.csv").read_bytes() == b"precious,data,without,newline"


def test_oracle_checks_eval_rows_before_planning(d: Path, capsys) -> None:
    """``oracle --eval`` with no episode rows fails before any tour is planned or written."""
    out = d / "or_early"
    argv = ["oracle", "--maps", G, "--trials", "1", "--out", str(out), "--eval", str(d / "ev_header_only")]
    assert_one_error(*run_cli(capsys, argv), "no episodes")
    assert not out.exists()


def test_failed_train_seed_writes_no_run(d: Path, capsys) -> None:
    out = d / "seedrun"
    assert_one_error(*run_cli(capsys, ["train", "--out", str(out), "--maps", G, "--seed", "-1", "--quiet"]))
    assert not (out / "config.json").exists()


def test_damaged_lines_are_reported(tmp_path: Path, capsys) -> None:
    """evaluate-report keeps the good rows and says, in one warning line, how many lines it skipped."""
    bad = [
        _episode_row(trial="1", path_length_m="xyz"),
        _episode_row(trial="3", path_length_m="-11.7"),  # no path is negative
        _episode_row(trial="4", path_length_m="inf"),
        _episode_row(trial="5", start_x_m="nan"),
    ]
    _write_episodes(tmp_path / "ev", [_episode_row(), *bad])
    with open(tmp_path / "ev" / "episodes.csv", "a") as f:
        f.write("m,greedy,2\n")  # a line cut short
    rc, err = run_cli(capsys, ["evaluate-report", str(tmp_path / "ev"), "--no-figures"])
    assert rc == 0, err
    assert "Traceback" not in err
    assert err.strip().splitlines() == [
        f"frontier4d: warning: {tmp_path / 'ev' / 'episodes.csv'}: skipped 5 damaged line(s)"
    ]
    assert "| m | greedy | 1 |" in (tmp_path / "ev" / "summary.md").read_text()


def test_os_errors_name_the_file_and_keep_the_results(tmp_path: Path, capsys) -> None:
    # a folder in the way of a file to write: one line naming it; what was saved stays
    demo = tmp_path / "demo"
    (demo / "episode.json").mkdir(parents=True)
    rc, err = run_cli(capsys, ["demo", "--map", G, "--policy", "greedy", "--out", str(demo)])
    assert_one_error(rc, err, str(demo / "episode.json"), "Is a directory")
    assert (demo / "exploration.png").is_file()
    out = tmp_path / "ev"
    assert run_cli(capsys, ["evaluate", "--maps", G, *EV, "--trials", "2", "--out", str(out)])[0] == 0
    (out / "summary.csv").unlink()
    (out / "summary.csv").mkdir()
    rc, err = run_cli(capsys, ["evaluate-report", str(out), "--no-figures"])
    assert_one_error(rc, err, str(out / "summary.csv"), "Is a directory")
    (out / "summary.csv").rmdir()
    # a damaged trace costs its figures, with a warning, not the report; a damaged map copy is rewritten
    traces = sorted((out / "traces").glob("*.npz"))
    traces[0].write_bytes(b"")
    grid = next((out / "maps").glob("*.npz"))
    grid.write_bytes(b"")
    rc, err = run_cli(capsys, ["evaluate-report", str(out)])
    assert rc == 0 and "Traceback" not in err and "unreadable trace" in err and "unreadable map grid" in err
    assert run_cli(capsys, ["evaluate", "--maps", G, *EV, "--trials", "2", "--out", str(out)])[0] == 0
    from frontier4d.evaluation.records import load_map_grid

    assert load_map_grid(out, grid.stem) is not None


def test_junk_trace_is_a_warning_and_the_report_is_written(d: Path, capsys) -> None:
    rc, err = run_cli(capsys, ["evaluate-report", str(d / "ev_bad_trace")])
    assert rc == 0 and "Traceback" not in err
    assert "frontier4d: warning:" in err and "m__greedy__0.npz: unreadable trace" in err
    assert (d / "ev_bad_trace" / "summary.md").is_file()


def test_every_episode_failing_is_an_error(tmp_path: Path, capsys) -> None:
    out = tmp_path / "ev"
    rc, err = run_cli(capsys, ["evaluate", "--maps", G, *EV, "--max-points", "1", "--out", str(out)])
    assert_one_error(rc, err, "1 of 1 episodes ended in an error", "max_points=1", "episodes.csv")
    assert (out / "episodes.csv").is_file() and (out / "summary.csv").is_file()


def test_full_stdout_is_one_line(tmp_path: Path) -> None:
    import subprocess
    import sys

    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full")
    with open("/dev/full", "w") as full:
        res = subprocess.run(
            [sys.executable, "-m", "frontier4d.cli", "maps", "info", G],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
    assert res.returncode == 1 and "Traceback" not in res.stderr, res.stderr
    assert res.stderr.strip() == "frontier4d: error: No space left on device"


def test_data_folder_variable_that_is_not_a_folder(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.setenv("FRONTIER4D_DATA", str(tmp_path / "nowhere"))
    rc, err = run_cli(capsys, ["maps", "info", "0004d52d1aeeb8ae6de39d6bd993e992"])
    assert_one_error(rc, err, f"FRONTIER4D_DATA={tmp_path / 'nowhere'}: not a folder")


def test_closed_stdout_is_quiet() -> None:
    # `frontier4d ... | head`: the reader goes away; exit as a tool killed by SIGPIPE, no traceback
    import subprocess
    import sys

    p = subprocess.Popen(
        [sys.executable, "-m", "frontier4d.cli", "maps", "info", G],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 141 and err == ""
