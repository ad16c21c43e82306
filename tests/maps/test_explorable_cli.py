"""``frontier4d maps explorable``: the free cells each explored-ratio definition counts."""

from __future__ import annotations

import numpy as np

from frontier4d.cli import main


def _pocket_npy(tmp_path):
    g = np.ones((60, 140), dtype=np.uint8)
    g[5:53, 5:53] = 0
    g[28:30, 53:56] = 0  # a slit too narrow for the robot
    g[20:38, 56:130] = 0  # a corridor the robot only sees into
    path = tmp_path / "pocket.npy"
    np.save(path, g)
    return path


def test_table_counts_both_definitions(tmp_path, capsys):
    path = _pocket_npy(tmp_path)
    assert main(["maps", "explorable", str(path), "--meter2pixel", "16"]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.startswith("| pocket"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    free, reach, obs = int(cells[1]), int(cells[2].split()[0]), int(cells[3].split()[0])
    assert free == 48 * 48 + 6 + 18 * 74 and reach == free and obs < reach
    assert "laser 2 m / 180 deg" in out
    assert main(["maps", "explorable", str(path), "--env", "sim.laser_range_m=8"]) == 0
    row8 = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("| pocket"))
    assert int(row8.strip("|").split("|")[3].split()[0]) > obs


def test_non_simulator_setting_is_refused(tmp_path, capsys):
    path = _pocket_npy(tmp_path)
    assert main(["maps", "explorable", str(path), "--env", "max_points=5"]) != 0
    assert "sim.FIELD=VALUE" in capsys.readouterr().err
