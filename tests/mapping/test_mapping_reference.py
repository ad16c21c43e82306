"""Property tests: the numba state pipeline equals the scipy reference on random belief maps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from frontier4d.errors import PoseError
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.mapping import build_state, modified_dijkstra, walkable_map
from frontier4d.mapping.state_reference import reference_dijkstra, reference_state, reference_walkable

RES = 1.0 / 16.0
# mostly free maps, so that most draws have a reachable region worth comparing
_codes = st.sampled_from([FREE, FREE, FREE, FREE, OCCUPIED, UNKNOWN])


@st.composite
def belief_and_start(draw):
    h = draw(st.integers(2, 18))
    w = draw(st.integers(2, 18))
    belief = draw(arrays(np.uint8, (h, w), elements=_codes))
    r = draw(st.integers(0, h - 1))
    c = draw(st.integers(0, w - 1))
    radius = draw(st.sampled_from([0.0, 1.0, 1.5, 2.4]))
    return belief, (r, c), radius


@settings(max_examples=150, deadline=None)
@given(belief_and_start())
def test_walkable_and_dijkstra_match_reference(case):
    belief, start, radius = case
    walk = walkable_map(belief, radius)
    np.testing.assert_array_equal(walk, reference_walkable(belief, radius))
    try:
        ref_dist, ref_contour, ref_src = reference_dijkstra(walk, start)
    except PoseError:
        with pytest.raises(PoseError):
            modified_dijkstra(walk, start)
        return
    res = modified_dijkstra(walk, start)
    assert res.source_rc == ref_src
    np.testing.assert_array_equal(np.isfinite(res.dist), np.isfinite(ref_dist))
    fin = np.isfinite(ref_dist)
    np.testing.assert_allclose(res.dist[fin], ref_dist[fin], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(np.sort(res.contour), ref_contour)
    # every parent chain is a legal path whose length is the distance
    h, w = walk.shape
    for u in np.flatnonzero(fin.reshape(-1))[:40]:
        path = res.path_to(*divmod(int(u), w))
        assert tuple(path[0]) == res.source_rc
        assert walk[path[:, 0], path[:, 1]].all()
        steps = np.diff(path, axis=0)
        diag = np.abs(steps).sum(axis=1) == 2
        for (r0, c0), (dr, dc) in zip(path[:-1][diag], steps[diag], strict=True):
            assert walk[r0 + dr, c0] and walk[r0, c0 + dc]
        length = diag.sum() * math.sqrt(2.0) + (~diag).sum()
        assert length == pytest.approx(res.dist.reshape(-1)[u], abs=1e-9)


@settings(max_examples=120, deadline=None)
@given(belief_and_start())
def test_state_sets_match_reference(case):
    belief, start, radius = case
    radius_m = radius * RES
    try:
        ref = reference_state(belief, start, RES, radius_m)
    except PoseError:
        with pytest.raises(PoseError):
            build_state(belief, start, None, RES, None, radius_m)
        return
    st_ = build_state(belief, start, None, RES, None, radius_m)
    w = belief.shape[1]
    got_f = np.sort(st_.cells[: st_.n_frontier, 0] * w + st_.cells[: st_.n_frontier, 1])
    got_o = np.sort(st_.cells[st_.n_frontier :, 0] * w + st_.cells[st_.n_frontier :, 1])
    np.testing.assert_array_equal(got_f, ref.frontier)
    np.testing.assert_array_equal(got_o, ref.obstacle)
    assert st_.n_frontier_groups == ref.n_frontier_groups
    np.testing.assert_allclose(st_.points, ref.points, atol=1e-6)
    assert np.all(st_.points[: st_.n_frontier, 2] == 1.0)
    assert np.all(st_.points[st_.n_frontier :, 2] == 0.0)


@settings(max_examples=80, deadline=None)
@given(belief_and_start(), st.integers(0, 30), st.integers(0, 30), st.integers(0, 30), st.integers(0, 30))
def test_windowed_state_on_a_large_unknown_grid_matches_reference(case, top, left, bottom, right):
    # build_state searches the known part of the grid only: with the map inside a wide unknown border,
    # every output (and each whole-grid view) is still the reference's on the whole grid
    small, (r, c), radius = case
    h, w = small.shape
    belief = np.full((h + top + bottom, w + left + right), UNKNOWN, dtype=np.uint8)
    belief[top : top + h, left : left + w] = small
    start = (r + top, c + left)
    radius_m = radius * RES
    try:
        ref = reference_state(belief, start, RES, radius_m)
    except PoseError:
        with pytest.raises(PoseError, match=rf"start cell \({start[0]}, {start[1]}\)"):
            build_state(belief, start, None, RES, None, radius_m)
        return
    st_ = build_state(belief, start, None, RES, None, radius_m)
    r0, r1, c0, c1 = st_.window
    assert r0 >= top - 5 and c0 >= left - 5 and r1 <= top + h + 5 and c1 <= left + w + 5
    np.testing.assert_allclose(st_.points, ref.points, atol=1e-6)
    assert st_.n_frontier_groups == ref.n_frontier_groups
    assert st_.source_rc == ref.source_rc
    np.testing.assert_array_equal(st_.walkable, ref.walkable)
    np.testing.assert_array_equal(np.isfinite(st_.dist_cells), np.isfinite(ref.dist))
    fin = np.isfinite(ref.dist)
    np.testing.assert_allclose(st_.dist_cells[fin], ref.dist[fin], rtol=0, atol=1e-9)
    for i in range(st_.n_points):
        path = st_.point_path(i)
        assert tuple(path[0]) == st_.source_rc and tuple(path[-1]) == tuple(st_.cells[i])
        np.testing.assert_array_equal(path, walk_whole_grid_parents(st_, *st_.cells[i]))


def walk_whole_grid_parents(state, row, col):
    """The path read off the whole-grid ``parent`` view (flat indices of the grid), cell by cell."""
    w = state.grid_shape[1]
    out = [(int(row), int(col))]
    u = int(row) * w + int(col)
    while state.parent[u] >= 0:
        u = int(state.parent[u])
        out.append(divmod(u, w))
    return np.array(out[::-1], dtype=np.int64)
