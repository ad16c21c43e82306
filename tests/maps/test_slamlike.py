"""Seeded SLAM-like map noise (maps.slamlike) and the ``slamlike:`` map spec."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from frontier4d.errors import MapError
from frontier4d.maps import load_map, resolve_map_specs
from frontier4d.maps.slamlike import SlamNoiseConfig, parse_slamlike_spec, slamlike


def _cspace_largest(grid: np.ndarray, radius_cells: float = 2.4) -> int:
    k = int(radius_cells)
    y, x = np.ogrid[-k : k + 1, -k : k + 1]
    free = ~ndimage.binary_dilation(grid != 0, structure=x * x + y * y <= radius_cells**2)
    lab, n = ndimage.label(free, structure=np.ones((3, 3), dtype=bool))
    return int(np.bincount(lab.reshape(-1))[1:].max()) if n else 0


def test_same_seed_same_grid_other_seed_other_grid():
    base = load_map("generated:5")
    a, b = slamlike(base, 7), slamlike(base, 7)
    assert np.array_equal(a.grid, b.grid)
    c = slamlike(base, 8)
    assert not np.array_equal(a.grid, c.grid)
    assert a.name == "generated-5-medium-slamlike7" and a.metadata["slamlike"]["seed"] == 7


def test_every_defect_is_there_and_the_map_stays_explorable():
    base = load_map("generated:5")
    noisy = slamlike(base, 1)
    changed = noisy.grid != base.grid
    assert 0.01 < changed.mean() < 0.2
    # speckle and clutter: obstacle components inside what was free space
    lab, n = ndimage.label((noisy.grid == 1) & (base.grid == 0))
    sizes = np.bincount(lab.reshape(-1))[1:]
    assert (sizes == 1).sum() > 50 and (sizes > 20).sum() >= 5
    # ragged walls: the obstacle boundary is longer; missing wall cells: former obstacles now free
    assert ((noisy.grid == 0) & (base.grid == 1)).sum() > 100

    def edge(g: np.ndarray) -> int:
        d = g.astype(np.int8)
        return np.count_nonzero(np.diff(d, axis=0)) + np.count_nonzero(np.diff(d, axis=1))

    assert edge(noisy.grid) > 1.3 * edge(base.grid)
    # the robot's configuration space stays one large component
    assert _cspace_largest(noisy.grid) >= 0.8 * _cspace_largest(base.grid)


def test_spec_forms():
    assert parse_slamlike_spec("generated:3") is None
    assert parse_slamlike_spec("slamlike:generated:3") == (0, "generated:3")
    assert parse_slamlike_spec("slamlike:12:generated:3:small") == (12, "generated:3:small")
    m = load_map("slamlike:4:generated:3:small")
    assert np.array_equal(m.grid, slamlike(load_map("generated:3:small"), 4).grid)
    assert np.array_equal(
        load_map("slamlike:generated:3:small").grid, slamlike(load_map("generated:3:small")).grid
    )
    assert resolve_map_specs(["slamlike:2:generated:1"]) == ["slamlike:2:generated:1"]
    with pytest.raises(MapError, match="slamlike"):
        load_map("slamlike:")
    with pytest.raises(MapError, match="slamlike"):
        load_map("slamlike:3:")


def test_bad_settings_are_map_errors():
    base = load_map("generated:3:small")
    with pytest.raises(MapError, match="speckle_prob"):
        slamlike(base, 0, SlamNoiseConfig(speckle_prob=2.0))
    with pytest.raises(MapError, match="clutter_size_m"):
        slamlike(base, 0, SlamNoiseConfig(clutter_size_m=(0.5, 0.1)))
    with pytest.raises(MapError, match="seed"):
        slamlike(base, -1)


def test_no_noise_is_the_map_itself():
    base = load_map("generated:3:small")
    quiet = SlamNoiseConfig(
        clutter_per_m2=0.0, ragged_frac=0.0, missing_wall_frac=0.0, gaps_per_m2=0.0, speckle_prob=0.0
    )
    assert np.array_equal(slamlike(base, 3, quiet).grid, base.grid)
