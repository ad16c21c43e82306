"""``voxel_keep`` (one pass into a dense array of voxels, or a sort when the cloud's box is large) keeps
exactly the points a plain sort by (voxel, d, index) keeps: ties in ``d``, NaN and negative
coordinates included."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from frontier4d.nets.cloud import VOXEL_DENSE_FACTOR, VOXEL_DENSE_MIN, voxel_keep


def _reference(points: np.ndarray, voxel_size_m: float) -> np.ndarray:
    """The first of each voxel in the order (voxel, d, index): NaN sorts after every number."""
    if points.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    keys = np.floor(points[:, :2].astype(np.float64) / voxel_size_m).astype(np.int64)
    order = np.lexsort((np.arange(points.shape[0]), points[:, 3], keys[:, 1], keys[:, 0]))
    ks = keys[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = np.any(ks[1:] != ks[:-1], axis=1)
    return np.sort(order[first])


def _cloud(rng: np.random.Generator, n: int, cells: int, nan_frac: float) -> np.ndarray:
    """Cell centres (1/16 m cells) around the origin, ``d`` on a coarse scale (many ties)."""
    pts = np.zeros((n, 4), dtype=np.float32)
    pts[:, :2] = (rng.integers(-cells, cells, (n, 2)) + 0.5) / 16.0
    pts[:, 2] = rng.integers(0, 2, n)
    pts[:, 3] = np.round(rng.random(n) * 4.0, 1)
    pts[rng.random(n) < nan_frac, 3] = np.nan
    pts[rng.random(n) < 0.05, 3] = -0.0
    return pts


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(0, 400),
    cells=st.integers(1, 200),
    nan_frac=st.sampled_from([0.0, 0.1, 0.6]),
    voxel=st.sampled_from([0.0625, 0.125, 0.25, 0.3]),
)
def test_voxel_keep_equals_the_sorted_reference(seed, n, cells, nan_frac, voxel) -> None:
    pts = _cloud(np.random.default_rng(seed), n, cells, nan_frac)
    np.testing.assert_array_equal(voxel_keep(pts, voxel), _reference(pts, voxel))


def test_a_cloud_spread_wider_than_the_dense_array_or_unbounded_takes_the_sort() -> None:
    rng = np.random.default_rng(1)
    pts = _cloud(rng, 300, 50, 0.1)
    pts[:2, :2] = [[-1e4, -1e4], [1e4, 1e4]]  # a box of 1.6e9 voxels at 0.25 m
    assert 8e4 * 8e4 > VOXEL_DENSE_FACTOR * len(pts) + VOXEL_DENSE_MIN
    keep = voxel_keep(pts, 0.25)
    np.testing.assert_array_equal(keep, _reference(pts, 0.25))
    np.testing.assert_array_equal(voxel_keep(pts[keep], 0.25), np.arange(len(keep)))  # idempotent
    pts = _cloud(rng, 50, 20, 0.0)
    pts[3, 0] = np.inf  # no dense array for a cloud with a point at infinity: the sort, as before
    with np.errstate(invalid="ignore"):  # its voxel key is no integer, in either
        np.testing.assert_array_equal(voxel_keep(pts, 0.25), _reference(pts, 0.25))
