"""``move_masks`` (the compiled, vectorised pass) against the diagonal rule written per cell, and the
heap path of a state against the whole heap search's."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from frontier4d.mapping.dijkstra import NEIGHBOUR_DC, NEIGHBOUR_DR, heap_path, modified_dijkstra, move_masks


def _masks_reference(walk: np.ndarray) -> np.ndarray:
    h, w = walk.shape
    out = np.zeros(h * w, dtype=np.uint8)

    def ok(r: int, c: int) -> bool:
        return 0 <= r < h and 0 <= c < w and bool(walk[r, c])

    for r in range(h):
        for c in range(w):
            for k in range(8):
                rr, cc = r + NEIGHBOUR_DR[k], c + NEIGHBOUR_DC[k]
                step = ok(rr, cc) and (k < 4 or (ok(rr, c) and ok(r, cc)))
                out[r * w + c] |= np.uint8(step) << k
    return out


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    shape=st.tuples(st.integers(1, 23), st.integers(1, 37)),
    p=st.sampled_from([0.3, 0.7, 0.95, 1.0]),
)
def test_move_masks_equal_the_rule_per_cell(seed: int, shape: tuple[int, int], p: float) -> None:
    walk = np.random.default_rng(seed).random(shape) < p
    assert np.array_equal(move_masks(walk), _masks_reference(walk))


@pytest.mark.parametrize("seed", range(5))
def test_heap_path_is_the_whole_searchs_path(seed: int) -> None:
    rng = np.random.default_rng(seed)
    walk = rng.random((30, 41)) < 0.75
    free = np.argwhere(walk)
    src = tuple(int(v) for v in free[rng.integers(len(free))])
    full = modified_dijkstra(walk, src, 0)
    for r, c in free[rng.choice(len(free), size=25, replace=False)]:
        if np.isfinite(full.dist[r, c]):
            assert np.array_equal(heap_path(walk, src, (int(r), int(c))), full.path_to(int(r), int(c)))
