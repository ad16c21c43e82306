"""Exact rasterisation of small hand-made polygons (cv2.drawContours semantics) + a property test."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from frontier4d.maps.raster import fill_polygon, houseexpo_pixel_vertices, rasterize_houseexpo


def test_triangle_exact():
    # derived by hand: scanlines fill ceil(xl)..floor(xr) with 16.16 fixed-point edges, plus the 8-connected
    # Bresenham boundary (1,1)-(2,2)-(2,3)-(3,4) and (3,4)-(4,3)-(4,2)-(5,1)
    got = fill_polygon((6, 7), [[1, 1], [5, 1], [3, 4]]).astype(int)
    want = np.array(
        [
            [0, 0, 0, 0, 0, 0, 0],
            [0, 1, 1, 1, 1, 1, 0],
            [0, 0, 1, 1, 1, 0, 0],
            [0, 0, 1, 1, 1, 0, 0],
            [0, 0, 0, 1, 0, 0, 0],
            [0, 0, 0, 0, 0, 0, 0],
        ]
    )
    np.testing.assert_array_equal(got, want)


def test_rectangle_includes_boundary():
    got = fill_polygon((5, 6), [[1, 1], [4, 1], [4, 3], [1, 3]])
    want = np.zeros((5, 6), bool)
    want[1:4, 1:5] = True
    np.testing.assert_array_equal(got, want)


def test_one_pixel_thin_wall_survives():
    # a slit from the top edge down to row 6 leaves column 5, rows 1..5, as a 1-px obstacle wall
    verts = [[1, 1], [4, 1], [4, 6], [6, 6], [6, 1], [9, 1], [9, 9], [1, 9]]
    free = fill_polygon((11, 11), verts)
    assert not free[1:6, 5].any()
    assert free[1:6, 4].all() and free[1:6, 6].all()
    assert free[6, 5]  # the horizontal end of the slit is boundary, hence free
    assert free.sum() == 9 * 9 - 5


def test_diagonal_wall_stays_closed_for_4_connectivity():
    # slit between the diagonals (4,1)-(10,7) and (12,7)-(6,1): obstacle cells x = y + 4 for y = 1..6
    verts = [[1, 1], [4, 1], [10, 7], [12, 7], [6, 1], [14, 1], [14, 12], [1, 12]]
    free = fill_polygon((14, 16), verts)
    inner = ~free[1:13, 1:15]
    slit = {(y, x) for y, x in np.argwhere(inner)}
    assert slit == {(y - 1, y + 4 - 1) for y in range(1, 7)}
    band = free[1:7]
    lab, _ = ndimage.label(band)  # 4-connected
    assert lab[2, 2] != 0 and lab[2, 13] != 0
    assert lab[2, 2] != lab[2, 13], "free space leaks through the diagonal wall 4-connectedly"


def test_pseudoslam_transform_and_size():
    verts = np.array([[0.1, 0.1], [1.0, 0.1], [1.0, 0.5], [0.1, 0.5]])
    v, shape = houseexpo_pixel_vertices(verts, 16, 1)
    # int(1.6)=1, int(16.0)=16, int(8.0)=8 -> x 1..16, y 1..8 shifted to start at 1
    assert shape == (8 - 1 + 2, 16 - 1 + 2)
    assert v.min(axis=0).tolist() == [1, 1] and v.max(axis=0).tolist() == [16, 8]
    free = rasterize_houseexpo(verts, 16, 1)
    assert free.shape == shape and free[1:, 1:].all() and not free[0].any() and not free[:, 0].any()


# ---------------------------------------------------------------- property test against a plain reference


def _segments_cross(p1, p2, p3, p4) -> bool:
    def orient(a, b, c):
        v = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        return (v > 0) - (v < 0)

    def on_seg(a, b, c):
        return min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])

    o1, o2, o3, o4 = orient(p1, p2, p3), orient(p1, p2, p4), orient(p3, p4, p1), orient(p3, p4, p2)
    if o1 != o2 and o3 != o4:
        return True
    return any(
        o == 0 and on_seg(a, b, c)
        for o, a, b, c in ((o1, p1, p2, p3), (o2, p1, p2, p4), (o3, p3, p4, p1), (o4, p3, p4, p2))
    )


def _is_simple(v) -> bool:
    n = len(v)
    if len({tuple(p) for p in v}) != n:
        return False
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue
            if _segments_cross(v[i], v[(i + 1) % n], v[j], v[(j + 1) % n]):
                return False
    return True


def _reference(shape, v):
    """Even-odd test on integer pixel centres (exact integer arithmetic) + distances to the edges."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    inside = np.zeros(shape, bool)
    dist = np.full(shape, np.inf)
    n = len(v)
    for i in range(n):
        (x0, y0), (x1, y1) = v[i - 1], v[i]
        if y0 != y1:
            lo, hi = min(y0, y1), max(y0, y1)
            sel = (yy >= lo) & (yy < hi)
            # crossing strictly right of the point: x0 + (y - y0) (x1 - x0) / (y1 - y0) > x
            lhs = x0 * (y1 - y0) + (yy - y0) * (x1 - x0)
            rhs = xx * (y1 - y0)
            right = lhs > rhs if y1 > y0 else lhs < rhs
            inside ^= sel & right
        d = np.array([x1 - x0, y1 - y0], float)
        L2 = max(d @ d, 1e-12)
        t = np.clip(((xx - x0) * d[0] + (yy - y0) * d[1]) / L2, 0, 1)
        dist = np.minimum(dist, np.hypot(xx - (x0 + t * d[0]), yy - (y0 + t * d[1])))
    return inside, dist


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(0, 2 * np.pi, exclude_max=True), st.floats(2.0, 14.0)),
        min_size=3,
        max_size=9,
        unique_by=lambda t: round(t[0], 1),
    )
)
def test_fill_matches_even_odd_reference(polar):
    polar = sorted(polar)
    v = [(int(round(16 + r * np.cos(a))), int(round(16 + r * np.sin(a)))) for a, r in polar]
    if not _is_simple(v):
        return
    free = fill_polygon((33, 33), v)
    inside, dist = _reference((33, 33), v)
    on_edge = dist < 1e-9
    assert free[inside & ~on_edge].all(), "a pixel centre strictly inside was left empty"
    assert free[on_edge].all(), "a pixel centre on the polygon boundary was left empty"
    assert not free[~inside & (dist >= 1.0)].any(), "a pixel a full pixel outside was filled"
    for x, y in v:
        assert free[y, x]
