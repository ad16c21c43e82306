"""Dungeon / DARE / KTH / ROS / image / npy loaders, resampling, kind inference, spec resolution, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from frontier4d.errors import MapError
from frontier4d.maps import data_dir as maps_data_dir
from frontier4d.maps import infer_kind, load_map, resample_obstacles, resolve_map_specs

# ------------------------------------------------------------------------------------------ resampling


def test_resample_identity_up_and_down():
    a = np.zeros((4, 6), bool)
    a[1, 2] = True
    np.testing.assert_array_equal(resample_obstacles(a, 0.1, 0.1), a)
    up = resample_obstacles(a, 0.1, 0.05)  # every pixel -> 2x2 block
    np.testing.assert_array_equal(up, np.kron(a, np.ones((2, 2), bool)))
    down = resample_obstacles(np.kron(a, np.ones((2, 2), bool)), 0.05, 0.1)
    np.testing.assert_array_equal(down, a)


def test_downsampling_keeps_thin_diagonal_walls():
    a = np.zeros((40, 40), bool)
    idx = np.arange(40)
    a[idx, idx] = True  # 1-px diagonal wall at 0.05 m
    d = resample_obstacles(a, 0.05, 0.0625)
    assert d.shape == (32, 32)
    from scipy import ndimage

    lab, n = ndimage.label(~d)  # 4-connected free space
    assert n == 2  # the wall still separates the two triangles


# ------------------------------------------------------------------------------------------ ROS


def _write_pgm(path, arr):
    Image.fromarray(arr.astype(np.uint8), mode="L").save(path)


def test_ros_yaml_trinary_exact(tmp_path):
    img = np.full((4, 5), 254, np.uint8)  # free
    img[0, :] = 0  # occupied (top image row)
    img[2, 3] = 205  # unknown -> obstacle
    _write_pgm(tmp_path / "m.pgm", img)
    (tmp_path / "m.yaml").write_text(
        "image: m.pgm\nresolution: 0.0625\norigin: [-1.0, 2.0, 0.5]\n"
        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    m = load_map(str(tmp_path / "m.yaml"))
    assert m.metadata["kind"] == "ros" and m.shape == (4, 5)
    want = np.zeros((4, 5), np.uint8)
    want[0, :] = 1
    want[2, 3] = 1
    np.testing.assert_array_equal(m.grid, np.flipud(want))  # row 0 = bottom of the ROS map
    assert m.origin_m == (-1.0, 2.0) and m.metadata["origin_yaw_rad"] == 0.5
    up = load_map(str(tmp_path / "m.yaml"), meter2pixel=32)
    assert up.shape == (8, 10)


def test_ros_negate_and_resample(tmp_path):
    img = np.zeros((10, 10), np.uint8)  # negate: 0 = free
    img[:, 5] = 255
    _write_pgm(tmp_path / "n.png", img)
    (tmp_path / "n.yml").write_text(
        "image: n.png\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 1\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    m = load_map(str(tmp_path / "n.yml"))
    assert m.shape == (8, 8)
    assert m.grid.sum(axis=1).min() >= 1  # the wall survives down-sampling in every row


# ------------------------------------------------------------------------------------------ images


def test_dungeon_rgba_synthetic(tmp_path):
    rgba = np.zeros((32, 48, 4), np.uint8)
    rgba[...] = (127, 127, 127, 255)
    rgba[4:28, 4:44] = (195, 195, 194, 255)
    rgba[8:12, 8:12] = (255, 216, 0, 255)
    Image.fromarray(rgba, mode="RGBA").save(tmp_path / "d.png")
    assert infer_kind(tmp_path / "d.png") == "dungeon"
    m = load_map(str(tmp_path / "d.png"), resolution_m=1 / 16)
    want = np.ones((32, 48), np.uint8)
    want[4:28, 4:44] = 0
    np.testing.assert_array_equal(m.grid, want)
    assert m.start_cell == (10, 10)
    assert load_map(str(tmp_path / "d.png")).shape == (26, 38)  # default 0.05 m/px


def test_dungeon_dare_ariadne_real(data_dir):
    for p in [
        data_dir / "dungeon_maps" / "train" / "img_1000.png",
        data_dir / "dare" / "maps_test" / "1.png",
        data_dir / "ariadne" / "easy" / "img_69.png",
    ]:
        if not p.exists():
            continue
        m = load_map(str(p))
        assert m.metadata["kind"] == "dungeon"
        h, w = Image.open(p).size[::-1]
        assert m.shape == (round(h * 0.05 * 16), round(w * 0.05 * 16))
        assert m.start_cell is not None and m.grid[m.start_cell] == 0


def test_kth_real(data_dir):
    folder = data_dir / "kth_mapex" / "50052748"
    m = load_map(str(folder))
    occ = np.asarray(Image.open(folder / "occ_map.png"))
    valid = np.asarray(Image.open(folder / "valid_space.png"))
    assert m.metadata["kind"] == "kth" and m.name == "50052748"
    assert m.shape == (round(occ.shape[0] * 1.6), round(occ.shape[1] * 1.6))
    free_src = ((occ == 254) & (valid > 0)).mean()
    assert abs((m.grid == 0).mean() - free_src) < 0.01
    np.testing.assert_array_equal(load_map(str(folder / "occ_map.png")).grid, m.grid)


def test_plain_image_needs_kind(tmp_path):
    a = np.zeros((20, 20), np.uint8)
    a[5:15, 5:15] = 255
    a[0, 0] = 100
    Image.fromarray(a).save(tmp_path / "plain.png")
    with pytest.raises(MapError, match=r"plain\.png: cannot tell .* image:.*plain\.png .*kind="):
        load_map(str(tmp_path / "plain.png"))
    m = load_map(str(tmp_path / "plain.png"), kind="image", resolution_m=1 / 16)
    np.testing.assert_array_equal(m.grid == 0, a == 255)
    # the kind named in the spec, where only a spec can be given (frontier4d evaluate --maps)
    np.testing.assert_array_equal(
        load_map(f"image:{tmp_path / 'plain.png'}", resolution_m=1 / 16).grid, m.grid
    )
    with pytest.raises(MapError, match="names kind 'image' but --kind / kind= gives 'npy'"):
        load_map(f"image:{tmp_path / 'plain.png'}", kind="npy")
    with pytest.raises(MapError, match="file not found"):
        load_map(f"image:{tmp_path / 'absent.png'}")
    with pytest.raises(MapError, match="a folder, not a map file"):
        load_map(str(tmp_path), kind="image")


def test_kind_prefix_reaches_every_map_of_a_folder_or_list(tmp_path):
    maps = tmp_path / "maps"
    maps.mkdir()
    for name in ("b.png", "a.png"):
        Image.fromarray(np.full((8, 8), 255, np.uint8)).save(maps / name)
    want = [f"image:{maps / 'a.png'}", f"image:{maps / 'b.png'}"]
    assert resolve_map_specs([f"image:{maps}"]) == want
    (tmp_path / "list.txt").write_text("image:maps/a.png\nimage:maps/b.png  # two plain images\n")
    assert resolve_map_specs([str(tmp_path / "list.txt")]) == want


def test_npy_roundtrip(tmp_path):
    g = np.ones((10, 12), np.uint8)
    g[2:8, 3:9] = 0
    np.save(tmp_path / "g.npy", g)
    m = load_map(str(tmp_path / "g.npy"))
    np.testing.assert_array_equal(m.grid, g)
    assert load_map(str(tmp_path / "g.npy"), resolution_m=1 / 8).shape == (20, 24)


# ------------------------------------------------------------------------------------------ specs


def test_resolve_map_specs(tmp_path):
    for name in ("b.npy", "a.npy"):
        g = np.ones((6, 6), np.uint8)
        g[2:4, 2:4] = 0
        np.save(tmp_path / name, g)
    (tmp_path / "notes.md").write_text("x")
    lst = tmp_path / "list.txt"
    lst.write_text("# maps\n0004d52d1aeeb8ae6de39d6bd993e992\n\na.npy  # relative\ngenerated:4:small\n")
    out = resolve_map_specs([str(tmp_path), str(lst), "generated:7"])
    assert out == [
        str(tmp_path / "a.npy"),
        str(tmp_path / "b.npy"),
        "0004d52d1aeeb8ae6de39d6bd993e992",
        str(tmp_path / "a.npy"),
        "generated:4:small",
        "generated:7",
    ]


def test_data_dir_env(tmp_path, monkeypatch):
    monkeypatch.setenv("FRONTIER4D_DATA", str(tmp_path))
    assert maps_data_dir() == tmp_path
    with pytest.raises(MapError, match="0123456789abcdef0123456789abcdef"):
        load_map("0123456789abcdef0123456789abcdef")


# ------------------------------------------------------------------------------------------ bad inputs


def _bad_inputs(tmp_path):
    cases = {}
    cases["missing.json"] = None
    (tmp_path / "trunc.json").write_text('{"verts": [[0.1, 0.1], [1.0')
    (tmp_path / "two.json").write_text(json.dumps({"verts": [[0.1, 0.1], [1.0, 1.0]]}))
    Image.fromarray(np.full((10, 10), 127, np.uint8)).save(tmp_path / "nofree.png")
    cases["nofree.png"] = {"kind": "dungeon"}
    (tmp_path / "noimg.yaml").write_text("image: gone.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    _write_pgm(tmp_path / "ok.pgm", np.full((4, 4), 254, np.uint8))
    (tmp_path / "negres.yaml").write_text("image: ok.pgm\nresolution: -0.05\norigin: [0, 0, 0]\n")
    (tmp_path / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\nnot really")
    cases["broken.png"] = {"kind": "image"}
    np.save(tmp_path / "ok.npy", np.zeros((4, 4), np.uint8))
    cases["ok.npy"] = {"resolution_m": 0.0}
    cases["ok.pgm"] = {"kind": "bogus"}
    (tmp_path / "m.xyz").write_text("?")
    for n in ("trunc.json", "two.json", "noimg.yaml", "negres.yaml", "m.xyz"):
        cases[n] = {}
    return cases


def test_every_bad_input_is_a_maperror_naming_the_file(tmp_path):
    cases = _bad_inputs(tmp_path)
    for name, kw in cases.items():
        with pytest.raises(MapError) as ei:
            load_map(str(tmp_path / name), **(kw or {}))
        assert name in str(ei.value), (name, str(ei.value))
    msgs = {}
    for name in ("trunc.json", "two.json", "noimg.yaml", "negres.yaml"):
        with pytest.raises(MapError) as ei:
            load_map(str(tmp_path / name))
        msgs[name] = str(ei.value)
    assert "invalid JSON" in msgs["trunc.json"]
    assert "at least 3" in msgs["two.json"]
    assert "gone.pgm" in msgs["noimg.yaml"] and "not found" in msgs["noimg.yaml"]
    assert "resolution" in msgs["negres.yaml"]


def _write_yaml(tmp_path, name: str, body: str) -> str:
    _write_pgm(tmp_path / "room.pgm", np.pad(np.full((20, 20), 254, np.uint8), 2))
    (tmp_path / name).write_text("image: room.pgm\n" * ("image:" not in body) + body)
    return str(tmp_path / name)


@pytest.mark.parametrize(
    ("name", "body", "match"),
    [
        ("boolres.yaml", "resolution: true\n", "resolution must be a positive number"),
        ("nullimg.yaml", "image: null\nresolution: 0.05\n", "'image' must be an image file name, got None"),
        ("listimg.yaml", "image: [a, b]\nresolution: 0.05\n", "'image' must be an image file name"),
        ("nanorigin.yaml", "resolution: 0.05\norigin: [.nan, 0, 0]\n", "origin must be finite"),
        ("nanthresh.yaml", "resolution: 0.05\nfree_thresh: .nan\n", "free_thresh must be a number in"),
        ("bigthresh.yaml", "resolution: 0.05\noccupied_thresh: 65\n", r"occupied_thresh must be a number in"),
        ("infnegate.yaml", "resolution: 0.05\nnegate: .inf\n", "must be numbers"),
        ("hugeres.yaml", "resolution: 1000.0\n", "more than the limit"),
    ],
)
def test_bad_ros_yaml_fields(tmp_path, name, body, match):
    path = _write_yaml(tmp_path, name, body)
    with pytest.raises(MapError, match=match) as ei:
        load_map(path)
    assert name in str(ei.value)


def test_ros_resolution_written_without_exponent_sign(tmp_path):
    # YAML 1.1 reads 5e-2 (no dot, no exponent sign) as a string; ROS (yaml-cpp) reads it as a number
    m = load_map(_write_yaml(tmp_path, "e.yaml", "resolution: 5e-2\n"))
    assert m.metadata["source_resolution_m"] == 0.05 and m.shape == (19, 19)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
        (json.dumps({"verts": [["0", "0"], ["1", "0"], ["0", "1"]]}), "pairs of numbers"),
        (json.dumps({"verts": {"x": 1}}), "pairs of numbers"),
        (json.dumps({"verts": [[0, 0], [10**400, 0], [0, 1]]}), "pairs of numbers"),
        (json.dumps({"verts": [[0, 0], [1e6, 0], [0, 1e6]]}), "more than the limit"),
        (json.dumps({"verts": [[0, 0], [1e300, 0], [0, 1e300]]}), "more than the limit"),
    ],
    ids=["deep", "strings", "dict", "bigint", "huge", "huger"],
)
def test_bad_houseexpo_json(tmp_path, text, match):
    (tmp_path / "bad.json").write_text(text)
    with pytest.raises(MapError, match=match) as ei:
        load_map(str(tmp_path / "bad.json"))
    assert "bad.json" in str(ei.value)


def test_image_size_limits(tmp_path, monkeypatch):
    a = np.zeros((60, 60), np.uint8)
    a[5:55, 5:55] = 255
    Image.fromarray(a).save(tmp_path / "plain.png")
    with pytest.raises(MapError, match=r"plain\.png: the map would be 96000 x 96000 cells, more than"):
        load_map(str(tmp_path / "plain.png"), kind="image", resolution_m=100.0)  # no MemoryError
    with pytest.raises(MapError, match="resolution must be a positive number"):
        load_map(str(tmp_path / "plain.png"), kind="image", resolution_m=True)
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", 1000)  # 3600 pixels: a "decompression bomb"
    with pytest.raises(MapError, match=r"plain\.png: image too large"):
        load_map(str(tmp_path / "plain.png"), kind="image")


@pytest.mark.parametrize(
    ("spec", "kw", "match"),
    [
        (5, {}, "a map spec must be a path or string, got int 5"),
        (None, {}, "got NoneType None"),
        ("", {}, "empty map spec"),
        ("generated:0:small", {"kind": "bogus"}, "unknown map kind 'bogus'"),
    ],
)
def test_bad_map_specs(spec, kw, match):
    with pytest.raises(MapError, match=match):
        load_map(spec, **kw)


def test_bad_spec_lists(tmp_path):
    (tmp_path / "ids.txt").write_text("# nothing here yet\n\n")
    with pytest.raises(MapError, match=r"ids\.txt: map list holds no maps"):
        resolve_map_specs([str(tmp_path / "ids.txt")])
    with pytest.raises(MapError, match="empty map spec"):
        resolve_map_specs([""])  # not the current folder
    with pytest.raises(MapError, match="got int 3"):
        resolve_map_specs([3])
