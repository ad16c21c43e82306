"""``frontier4d maps export|show|info`` through ``frontier4d.cli.main``."""

from __future__ import annotations

import numpy as np

from frontier4d.cli import main
from frontier4d.maps import load_map


def test_export_roundtrip(tmp_path, capsys):
    out = tmp_path / "g.npy"
    assert main(["maps", "export", "generated:3:small", "--out", str(out)]) == 0
    g = np.load(out)
    assert g.dtype == np.uint8 and g.shape == (100, 100)
    np.testing.assert_array_equal(g, load_map("generated:3:small").grid)
    again = load_map(str(out))  # the exported .npy loads back identically
    np.testing.assert_array_equal(again.grid, g)
    assert "100x100" in capsys.readouterr().out


def test_export_with_options(tmp_path):
    src = tmp_path / "src.npy"
    g = np.ones((8, 8), np.uint8)
    g[2:6, 2:6] = 0
    np.save(src, g)
    out = tmp_path / "up.npy"
    assert main(["maps", "export", str(src), "--resolution-m", "0.125", "--out", str(out)]) == 0
    np.testing.assert_array_equal(np.load(out), np.kron(g, np.ones((2, 2), np.uint8)))


def test_show_writes_png(tmp_path):
    out = tmp_path / "m.png"
    assert main(["maps", "show", "generated:1:small", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_info(capsys):
    assert main(["maps", "info", "generated:2:64x80"]) == 0
    text = capsys.readouterr().out
    assert "64x80 cells" in text and "free area" in text and "0.0625 m/cell" in text


def test_bad_input_one_line_error(tmp_path, capsys):
    bad = tmp_path / "trunc.json"
    bad.write_text('{"verts": [[0.1')
    rc = main(["maps", "export", str(bad), "--out", str(tmp_path / "x.npy")])
    err = capsys.readouterr().err
    assert rc == 1
    assert "trunc.json" in err and "Traceback" not in err and err.count("\n") == 1
    rc = main(["maps", "info", str(tmp_path / "missing.yaml")])
    err = capsys.readouterr().err
    assert rc == 1 and "missing.yaml" in err and "not found" in err
