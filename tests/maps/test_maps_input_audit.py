"""Regression tests for the maps input-handling audit: every bad input is one ``frontier4d: error:`` line
(no traceback, no stray RuntimeWarning), messages name CLI flags, valid inputs load as before."""

from __future__ import annotations

import json
import re
import warnings

import numpy as np
import pytest
from PIL import Image

from frontier4d import cli
from frontier4d.errors import MapError
from frontier4d.maps import load_map

ERR = re.compile(r"^frontier4d: error: (.*)$", re.M)
WARN = re.compile(r"^frontier4d: warning: (.*)$", re.M)


def run(capsys: pytest.CaptureFixture, argv: list[str]) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of ``frontier4d argv``, with any RuntimeWarning an exception."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        try:
            rc = cli.main(argv)
        except SystemExit as exc:
            rc = exc.code
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def one_error(capsys: pytest.CaptureFixture, argv: list[str], *needles: str) -> str:
    rc, _, err = run(capsys, argv)
    assert rc not in (0, None), err
    assert "Traceback" not in err and "Warning" not in err, err
    lines = ERR.findall(err)
    assert len(lines) == 1 and err.count("\n") == 1, err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.fixture
def d(tmp_path):
    g = np.ones((20, 20), np.uint8)
    g[2:18, 2:18] = 0
    np.save(tmp_path / "ok.npy", g)
    np.save(tmp_path / "empty.npy", np.zeros((0, 0), np.uint8))
    img = np.zeros((20, 20), np.uint8)
    img[2:18, 2:18] = 254
    Image.fromarray(img).save(tmp_path / "room.pgm")
    verts = [[0.1, 0.1], [5.1, 0.1], [5.1, 4.1], [0.1, 4.1]]
    (tmp_path / "house.json").write_text(json.dumps({"verts": verts}))
    return tmp_path


def _yaml(d, name: str, body: str) -> str:
    (d / name).write_text("image: room.pgm\n" + body)
    return str(d / name)


# ------------------------------------------------------------------ 1. absurd resolutions: one line


@pytest.mark.parametrize(
    "argv",
    [
        ["{d}/ok.npy", "--resolution-m", "1e308"],
        ["{d}/ok.npy", "--resolution-m", "1e-300"],
        ["{d}/ok.npy", "--meter2pixel", "1e-300"],
        ["{d}/ok.npy", "--meter2pixel", "1e308"],
        ["{d}/room.pgm", "--kind", "image", "--meter2pixel", "1e-300"],
        ["{d}/house.json", "--meter2pixel", "1e308"],
        ["{d}/house.json", "--meter2pixel", "1e200"],
        ["{d}/house.json", "--meter2pixel", "1e-300"],
        ["generated:0:small", "--meter2pixel", "1e308"],
        ["generated:0:small", "--meter2pixel", "1e200"],
        ["generated:0:small", "--meter2pixel", "1e-300"],
        ["generated:0:64x64", "--meter2pixel", "1e308"],
    ],
)
def test_absurd_resolution_is_one_error_line(d, capsys, argv):
    line = one_error(capsys, ["maps", "info", *(a.format(d=d) for a in argv)])
    assert "resolution" in line or "meter2pixel" in line or "m/cell" in line, line
    assert re.search(r"\d{16}", line) is None, line  # no 200-digit numbers
    assert "inf x inf" not in line


def test_ros_yaml_huge_resolution(d, capsys):
    one_error(capsys, ["maps", "info", _yaml(d, "big.yaml", "resolution: 1e308\n")], "big.yaml", "resolution")
    huge = _yaml(d, "bigint.yaml", "resolution: 1" + "0" * 400 + "\n")
    assert len(one_error(capsys, ["maps", "info", huge], "bigint.yaml", "resolution")) < 200


# ------------------------------------------------------------------ 2. too coarse for the robot


def test_too_coarse_meter2pixel_is_refused(d, capsys):
    line = one_error(capsys, ["maps", "info", f"{d}/house.json", "--meter2pixel", "0.01"], "--meter2pixel")
    assert "too coarse" in line and "a cell would be 100 m wide" in line
    with pytest.raises(MapError, match="too coarse"):
        load_map(str(d / "ok.npy"), meter2pixel=0.5)
    with pytest.raises(MapError, match="too coarse"):
        load_map("generated:0", meter2pixel=0.9)
    # fine enough: 3 (with a larger robot, --env sim.robot_radius_m=0.4, a run at 3 cells/m works), 8,
    # the default 16, 100 px/m
    for m2p in (3, 8, 16, 100):
        assert load_map(str(d / "house.json"), meter2pixel=m2p).resolution_m == pytest.approx(1 / m2p)


def test_real_data_resolutions_still_load(data_dir):
    kth = sorted(p for p in (data_dir / "kth_mapex").iterdir() if (p / "occ_map.png").is_file())
    jsons = sorted((data_dir / "houseexpo" / "json").glob("*.json"))
    pngs = sorted((data_dir / "houseexpo" / "png_100ppm").glob("*.png"))
    if not (kth and jsons and pngs):
        pytest.skip("KTH / HouseExpo data not in the data folder")
    assert load_map(str(jsons[0])).resolution_m == 1 / 16
    m = load_map(str(kth[0]))  # 0.1 m/px resampled to 16 cells/m
    assert m.resolution_m == 1 / 16 and m.metadata["source_resolution_m"] == 0.1
    assert load_map(str(pngs[0]), meter2pixel=100).resolution_m == 0.01


# ------------------------------------------------------------------ 3. ROS yaml fields


def test_ros_thresholds_negate_and_raw_mode(d, capsys):
    # occupied_thresh below free_thresh: the ground truth reads free_thresh only, so it loads (as map_server)
    t = load_map(_yaml(d, "t.yaml", "resolution: 0.05\noccupied_thresh: 0.1\nfree_thresh: 0.5\n"))
    assert t.grid.size > 0
    for bad in ("2", "-1", "0.5", "'2'"):
        one_error(
            capsys, ["maps", "info", _yaml(d, "n.yaml", f"resolution: 0.05\nnegate: {bad}\n")], "negate"
        )
    want = load_map(_yaml(d, "n0.yaml", "resolution: 0.05\n")).grid
    for ok in ("0", "false", "'0'"):
        np.testing.assert_array_equal(
            load_map(_yaml(d, "n.yaml", f"resolution: 0.05\nnegate: {ok}\n")).grid, want
        )
    # a trinary image read in raw mode: its greys are unknown (as map_server reads them), with a warning
    cli.main(["maps", "info", _yaml(d, "raw.yaml", "resolution: 0.0625\nmode: raw\n")])
    err = capsys.readouterr().err
    assert "frontier4d: warning:" in err and "read as unknown" in err and "mode: trinary" in err
    # a real raw image (occupancy 0..100, 255 unknown): free iff 0
    raw = np.full((16, 16), 100, np.uint8)
    raw[2:14, 2:12] = 0
    raw[2:14, 12:14] = 255
    raw[5, 5] = 40
    Image.fromarray(raw).save(d / "raw.png")
    (d / "raw2.yaml").write_text("image: raw.png\nresolution: 0.0625\nmode: raw\n")
    m = load_map(str(d / "raw2.yaml"))
    np.testing.assert_array_equal(m.grid, np.flipud(raw != 0).astype(np.uint8))


# ------------------------------------------------------------------ 4. --kind / --seed with generated maps


def test_kind_and_seed_conflicts_with_generated_specs(d, capsys):
    one_error(capsys, ["maps", "info", "image:generated:1:small"], "generated", "no kind")
    one_error(capsys, ["maps", "info", "generated:1:small", "--kind", "npy"], "--kind", "no kind")
    one_error(capsys, ["maps", "info", f"{d}/ok.npy", "--kind", "generated"], "--kind", "generated")
    line = one_error(capsys, ["maps", "info", "generated:3", "--seed", "5"], "--seed")
    assert "3" in line and "5" in line
    for argv in (["generated:3:small", "--seed", "3"], ["generated", "--seed", "5"], ["generated:1:small"]):
        rc, out, err = run(capsys, ["maps", "info", *argv])
        assert rc == 0 and err == "", err
    rc, out, _ = run(capsys, ["maps", "info", "generated", "--kind", "generated", "--seed", "2"])
    assert rc == 0 and "generated-2-medium" in out
    assert load_map("generated:4:small", seed=4).name == "generated-4-small"
    with pytest.raises(MapError, match="seed"):
        load_map("generated:4:small", seed=5)


# ------------------------------------------------------------------ 5. .npy export at another resolution


def test_export_npy_at_other_resolution_warns(tmp_path, capsys):
    out = tmp_path / "m8.npy"
    rc, stdout, err = run(
        capsys, ["maps", "export", "generated:0:small", "--meter2pixel", "8", "--out", str(out)]
    )
    assert rc == 0 and "50x50" in stdout
    lines = WARN.findall(err)
    assert len(lines) == 1 and err.count("\n") == 1 and "--resolution-m 0.125" in lines[0], err
    # loaded as the warning says, the map has its true size (6.25 m = 100 cells at 16 cells/m)
    assert load_map(str(out), resolution_m=0.125).shape == (100, 100)
    rc, _, err = run(capsys, ["maps", "export", "generated:0:small", "--out", str(tmp_path / "m16.npy")])
    assert rc == 0 and err == ""


# ------------------------------------------------------------------ 6. messages


def test_messages_name_flags_and_say_what_is_wrong(d, capsys):
    (d / "ids.txt").write_text("# HouseExpo ids\n0004d52d1aeeb8ae6de39d6bd993e992\n")
    line = one_error(capsys, ["maps", "info", str(d / "ids.txt")], "ids.txt", "map list")
    assert "image:" not in line and "0004d52d1aeeb8ae6de39d6bd993e992" in line and "--maps" in line
    line = one_error(capsys, ["maps", "info", str(d / "empty.npy")], "empty.npy", "empty")
    assert "2-D" not in line
    one_error(capsys, ["maps", "info", f"image:{d}/ok.npy", "--kind", "npy"], "--kind")
    one_error(capsys, ["maps", "info", str(d / "room.pgm")], "--kind")
    one_error(capsys, ["maps", "info", "generated"], "--seed")


def test_maps_help_does_not_promise_folders(capsys):
    with pytest.raises(SystemExit):
        cli.main(["maps", "info", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "map file or folder" not in text and "KTH map folder" in text
