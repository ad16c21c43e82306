"""The fast paths of the dead-end rules and of the tours' group pieces give exactly what the generic
code gave: the disc erosion is scipy's, the pieces are those of the principal-axis split run on every
piece."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from frontier4d.planning.deadends import erode_disc
from frontier4d.planning.tours import split_group_rows


@pytest.mark.parametrize("radius", [1, 2, 3, 5])
@pytest.mark.parametrize("shape", [(1, 1), (3, 7), (40, 33), (120, 90)])
@pytest.mark.parametrize("p", [0.5, 0.9, 0.98])
def test_erode_disc_is_scipys_erosion(radius: int, shape: tuple[int, int], p: float) -> None:
    mask = np.random.default_rng(radius * 1000 + shape[0]).random(shape) < p
    yy, xx = np.mgrid[-radius : radius + 1, -radius : radius + 1]
    ref = ndimage.binary_erosion(mask, structure=(yy**2 + xx**2) <= radius**2, border_value=1)
    assert np.array_equal(erode_disc(mask, radius), ref)
    assert np.array_equal(erode_disc(mask, 0), mask)


def _split_every_piece(rows: np.ndarray, cells: np.ndarray, max_cells: float) -> list[np.ndarray]:
    """The split as it was: the principal axis of every piece, short or not."""
    out, todo = [], [(np.asarray(rows), np.asarray(cells, dtype=np.float64))]
    while todo:
        r, c = todo.pop()
        if len(r) < 2:
            out.append(r)
            continue
        centred = c - c.mean(axis=0)
        axis = np.linalg.svd(centred, full_matrices=False)[2][0]
        if axis[0] < 0 or (axis[0] == 0 and axis[1] < 0):
            axis = -axis
        proj = centred @ axis
        if proj.max() - proj.min() <= max_cells:
            out.append(r)
            continue
        median = np.median(proj)
        low = proj <= median
        if low.all():
            low = proj < median
            if not low.any():
                out.append(r)
                continue
        todo.append((r[~low], c[~low]))
        todo.append((r[low], c[low]))
    return out


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 120),
    max_cells=st.sampled_from([0.5, 1.0, 3.0, 8.0, 16.0, 32.0, 40.5]),
)
def test_split_group_rows_equals_the_split_of_every_piece(seed: int, n: int, max_cells: float) -> None:
    rng = np.random.default_rng(seed)
    # a frontier-like chain of cells (a random walk) plus some scatter, exact distances on the limit
    steps = rng.integers(-1, 2, size=(n, 2))
    cells = np.cumsum(steps, axis=0) + rng.integers(0, 3, size=(n, 2)) * (rng.random((n, 1)) < 0.2)
    rows = np.arange(n) * 3
    got = split_group_rows(rows, cells, max_cells)
    want = _split_every_piece(rows, cells, max_cells)
    assert len(got) == len(want) and all(np.array_equal(a, b) for a, b in zip(got, want, strict=True))
