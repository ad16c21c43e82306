"""``distances_between``: the early-stopped searches give exactly a full search's distances."""

from __future__ import annotations

import numpy as np

from frontier4d.mapping.dijkstra import distances_between, modified_dijkstra


def test_distances_between_equal_full_searches() -> None:
    rng = np.random.default_rng(0)
    walk = rng.random((60, 80)) > 0.25
    free = np.argwhere(walk)
    cells = free[rng.choice(len(free), size=7, replace=False)]
    dd = distances_between(walk, cells)
    for i, (r, c) in enumerate(cells):
        full = modified_dijkstra(walk, (int(r), int(c)), 0).dist
        assert np.array_equal(dd[i], full[cells[:, 0], cells[:, 1]])  # bit for bit, inf included
    assert np.all(np.diag(dd) == 0)
