"""HouseExpo JSON sizes, PNG-render recovery agreement and real png_100ppm sizes (data tests)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from frontier4d.maps import load_map
from frontier4d.maps.houseexpo import recover_houseexpo_polygon
from frontier4d.maps.raster import rasterize_houseexpo

JSON_SIZES = {  # (H, W) at 16 px/m, from houseexpo/index.csv (pseudoslam16_height_px, _width_px)
    "0004d52d1aeeb8ae6de39d6bd993e992": (131, 163),
    "0a1b29dba355df2ab02630133187bfab": (174, 183),
    "1f99717550c31ae321ca2313edceedcc": (77, 103),
    "3a977bda0c177c31c8c64e8076562d5a": (154, 200),
    "75555d2f4a69546c4c811f85bac572d9": (174, 102),
}


@pytest.mark.parametrize("map_id", sorted(JSON_SIZES))
def test_json_sizes(data_dir, map_id):
    m = load_map(str(data_dir / "houseexpo" / "json" / f"{map_id}.json"))
    assert m.shape == JSON_SIZES[map_id]
    assert m.resolution_m == 1 / 16 and m.name == map_id
    # pseudoSLAM border_pad = 1: the first row and column are outside the polygon
    assert m.grid[0].all() and m.grid[:, 0].all()
    by_id = load_map(map_id)  # bare id lookup in data_dir()
    np.testing.assert_array_equal(by_id.grid, m.grid)


@pytest.mark.parametrize("map_id", sorted(JSON_SIZES))
def test_png_recovery_agrees_with_json(data_dir, map_id):
    verts = np.asarray(json.loads((data_dir / "houseexpo" / "json" / f"{map_id}.json").read_text())["verts"])
    direct = rasterize_houseexpo(verts, 16, 1)
    render = rasterize_houseexpo(verts, 100, 25)  # as png_100ppm/SOURCE.md describes the renders
    assert render.shape == tuple(int(round(e * 100)) + 50 for e in np.ptp(verts[:, ::-1], axis=0))
    recovered = rasterize_houseexpo(recover_houseexpo_polygon(render), 16, 1)
    assert recovered.shape == direct.shape
    assert (recovered == direct).mean() >= 0.999


def test_png_recovery_with_douglas_peucker_is_close(data_dir):
    verts = np.asarray(
        json.loads((data_dir / "houseexpo" / "json" / "75555d2f4a69546c4c811f85bac572d9.json").read_text())[
            "verts"
        ]
    )
    render = rasterize_houseexpo(verts, 100, 25)
    poly = recover_houseexpo_polygon(render, simplify_tol_px=1.0)
    assert len(poly) <= len(verts)
    got = rasterize_houseexpo(poly, 16, 1)
    assert (got == rasterize_houseexpo(verts, 16, 1)).mean() >= 0.995


def test_real_png_100ppm_sizes_match_index(data_dir):
    rows = [
        r
        for r in csv.DictReader(open(data_dir / "houseexpo" / "index.csv"))
        if r["file"].startswith("png_100ppm/")
    ]
    rows = sorted(rows, key=lambda r: int(r["native_width_px"]) * int(r["native_height_px"]))[:6]
    assert rows
    for r in rows:
        m = load_map(str(data_dir / "houseexpo" / r["file"]))
        assert m.metadata["kind"] == "houseexpo-png"
        assert m.shape == (int(r["pseudoslam16_height_px"]), int(r["pseudoslam16_width_px"])), r["id"]
        assert 0.3 < (m.grid == 0).mean() < 1.0


def test_png_kind_inferred_from_content(data_dir, tmp_path):
    from PIL import Image

    from frontier4d.maps import infer_kind

    map_id = "1f99717550c31ae321ca2313edceedcc"
    src = data_dir / "houseexpo" / "json" / f"{map_id}.json"
    verts = np.asarray(json.loads(src.read_text())["verts"])
    png = tmp_path / "render.png"
    Image.fromarray(rasterize_houseexpo(verts, 100, 25).astype(np.uint8) * 255).save(png)
    assert infer_kind(png) == "houseexpo-png"
    np.testing.assert_array_equal(load_map(str(png)).grid, load_map(str(src)).grid)
