"""The simulator drawing and the benchmark's map builder (the timed benchmark itself is not a test)."""

from __future__ import annotations

import numpy as np
from PIL import Image

from frontier4d.bench.sim import rooms_and_corridors
from frontier4d.config import SimConfig
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.sim import Simulator
from frontier4d.viz.sim import belief_image, draw_belief


def test_draw_belief_png(tmp_path, two_rooms_map):
    sim = Simulator(two_rooms_map, SimConfig(), np.random.default_rng(0))
    sim.reset()
    for _ in range(5):
        sim.forward()
        sim.rotate(1)
    out = draw_belief(sim, tmp_path / "sub" / "belief.png", ground_truth=True)
    with Image.open(out) as im:
        assert im.format == "PNG" and im.size[0] > 100 and im.size[1] > 100
    img = belief_image(np.array([[FREE, OCCUPIED, UNKNOWN]], np.uint8))
    assert img.shape == (1, 3, 3) and tuple(img[0, 0]) == (255, 255, 255) and img[0, 1].max() < 50


def test_bench_map_is_connected_rooms():
    occ = rooms_and_corridors(256)
    assert occ.grid.shape == (256, 256)
    sim = Simulator(occ, SimConfig(), np.random.default_rng(0))
    sim.reset()
    free = int((sim.gt == 0).sum())
    assert sim.reachable_free.sum() == free  # every room is reachable through its doors
    assert 0.7 < free / occ.grid.size < 0.97
