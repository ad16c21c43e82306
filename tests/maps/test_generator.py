"""Procedural floor plans: determinism, sizes, one robot-traversable free component."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from frontier4d.errors import MapError
from frontier4d.maps import generate_floorplan, load_map
from frontier4d.maps.generator import _disk, ensure_traversable


def _traversable(grid: np.ndarray, radius_cells: int = 3) -> bool:
    free = grid == 0
    if ndimage.label(free)[1] != 1:
        return False
    cspace = ndimage.binary_erosion(free, structure=_disk(radius_cells), border_value=0)
    return ndimage.label(cspace)[1] == 1


@pytest.mark.parametrize(
    "size,shape",
    [("small", (100, 100)), ("medium", (256, 256)), ("large", (512, 512)), ((120, 300), (120, 300))],
)
def test_sizes_and_traversable(size, shape):
    for seed in range(3):
        for clutter in (False, True):
            m = generate_floorplan(seed, size=size, clutter=clutter)
            assert m.shape == shape
            assert m.grid.dtype == np.uint8 and set(np.unique(m.grid)) <= {0, 1}
            assert m.grid[0].all() and m.grid[-1].all() and m.grid[:, 0].all() and m.grid[:, -1].all()
            assert _traversable(m.grid), (size, seed, clutter)
            assert 0.5 < (m.grid == 0).mean() < 0.97


def test_deterministic_and_seed_dependent():
    a = generate_floorplan(11, clutter=True)
    b = generate_floorplan(11, clutter=True)
    c = generate_floorplan(12, clutter=True)
    np.testing.assert_array_equal(a.grid, b.grid)
    assert not np.array_equal(a.grid, c.grid)
    assert a.name == "generated-11-medium"


def test_medium_has_rooms_and_doors():
    m = generate_floorplan(4)
    assert m.metadata["n_rooms"] >= 6
    # rooms are separated: the free space has many cells at wall distance, but the cspace is connected
    assert _traversable(m.grid)


def test_huge_is_traversable():
    # Speed is a benchmark's job (0.3-0.6 s measured on the 2-core dev VM), never a timed assertion.
    m = generate_floorplan(1, size="huge", clutter=True)
    assert m.shape == (2048, 2048)
    assert m.metadata["filled_unreachable_cells"] == 0


def test_ensure_traversable_fills_pockets():
    g = np.ones((40, 60), np.uint8)
    g[2:38, 2:30] = 0  # big room
    g[2:38, 32:58] = 0  # second room behind a wall with a 2-cell gap (too narrow for the disc)
    g[18:20, 30:32] = 0
    out, filled = ensure_traversable(g, 3)
    assert filled == int((g == 0).sum() - (out == 0).sum()) > 0
    assert (out[2:38, 2:30] == 0).all()
    assert (out[5:35, 40:58] == 1).all()
    assert _traversable(out)


def test_generated_specs():
    m = load_map("generated:3:small")
    np.testing.assert_array_equal(m.grid, generate_floorplan(3, "small").grid)
    assert load_map("generated:3:80x90").shape == (80, 90)
    assert load_map("generated", seed=5).name == "generated-5-medium"
    assert load_map("generated:2", meter2pixel=8).shape == (128, 128)
    with pytest.raises(MapError, match="unknown size"):
        load_map("generated:3:gigantic")
    with pytest.raises(MapError, match="too small"):
        generate_floorplan(0, size=(8, 8))


@pytest.mark.parametrize(
    ("spec", "kw", "match"),
    [
        ("generated:-1:small", {}, "seed must be a non-negative integer, got -1"),
        ("generated", {"seed": 1.5}, "seed must be a non-negative integer, got 1.5"),
        ("generated", {"seed": "abc"}, "seed must be a non-negative integer"),
        ("generated:0:100000x100000", {}, r"100000 x 100000 cells, more than the limit"),
        ("generated:0:small", {"meter2pixel": float("inf")}, "meter2pixel must be a positive number"),
        ("generated:0:small", {"meter2pixel": True}, "meter2pixel must be a positive number"),
    ],
)
def test_bad_generated_specs(spec, kw, match):
    with pytest.raises(MapError, match=match):
        load_map(spec, **kw)
