"""Ray traversal, the numba laser vs the numpy reference, and the grid helpers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from scipy import ndimage

from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.sim.raycast import (
    DIR_EPS,
    RAY_CORNER,
    RAY_FREE,
    RAY_HIT,
    dilate_disc,
    disc_offsets,
    label_components,
    ray_capacity,
    scan_numba,
    segment_blocked_numba,
    trace_ray,
)
from frontier4d.sim.sim_reference import scan_numpy, segment_blocked_numpy, trace_rays_numpy


def _trace(grid, u0, v0, dx, dy, max_t):
    cap = ray_capacity(max_t)
    br, bc, bt = np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty(cap, np.float64)
    n, kind, t_hit, r1, c1, r2, c2 = trace_ray(grid, u0, v0, dx, dy, max_t, br, bc, bt)
    return list(zip(br[:n].tolist(), bc[:n].tolist(), strict=True)), bt[:n], kind, t_hit, (r1, c1), (r2, c2)


def test_axis_ray_exact_cells():
    g = np.zeros((3, 10), np.uint8)
    cells, ts, kind, t_hit, _, _ = _trace(g, 0.5, 1.5, 1.0, 0.0, 3.2)
    assert cells == [(1, 0), (1, 1), (1, 2), (1, 3)]
    np.testing.assert_allclose(ts, [0.0, 0.5, 1.5, 2.5])
    assert kind == RAY_FREE
    g[1, 3] = 1
    cells, ts, kind, t_hit, h1, _ = _trace(g, 0.5, 1.5, 1.0, 0.0, 3.2)
    assert cells == [(1, 0), (1, 1), (1, 2)] and kind == RAY_HIT and h1 == (1, 3) and t_hit == 2.5
    # a subnormal direction component counts as 0 (1 / d would overflow into inf * 0 = nan)
    tiny = _trace(g, 0.5, 1.0, 1.0, -2.2e-313, 3.2)
    assert tiny[0] == [(1, 0), (1, 1), (1, 2)] and tiny[3] == 2.5


def test_diagonal_ray_steps_through_corners_and_corner_rule():
    g = np.zeros((6, 6), np.uint8)
    d = math.sqrt(0.5)
    cells, ts, kind, _, _, _ = _trace(g, 0.5, 0.5, d, d, 4.0)
    assert cells == [(0, 0), (1, 1), (2, 2), (3, 3)]
    np.testing.assert_allclose(ts, [0.0, d, 3 * d, 5 * d])
    # one obstacle beside the corner: grazed, the ray goes on
    g[0, 1] = 1
    cells, _, kind, _, _, _ = _trace(g, 0.5, 0.5, d, d, 4.0)
    assert cells[:2] == [(0, 0), (1, 1)] and kind == RAY_FREE
    # two diagonal obstacles sharing the corner: blocked there, both are hit cells
    g[1, 0] = 1
    cells, _, kind, t_hit, h1, h2 = _trace(g, 0.5, 0.5, d, d, 4.0)
    assert cells == [(0, 0)] and kind == RAY_CORNER and {h1, h2} == {(0, 1), (1, 0)}
    assert t_hit == pytest.approx(d)


@settings(max_examples=150, deadline=None)
@given(
    u0=st.floats(0.01, 19.99),
    v0=st.floats(0.01, 19.99),
    ang=st.floats(-math.pi, math.pi),
    max_t=st.floats(0.5, 12.0),
)
@example(u0=1.0, v0=1.0, ang=-3.1415926535897927, max_t=3.0)  # sin(ang) = -5.7e-16, on a grid line
def test_traversal_is_exact_partition_of_the_segment(u0, v0, ang, max_t):
    """On an empty grid the visited cells are consecutive neighbours, their entry distances increase, and
    the midpoint of each cell's [entry, next entry] piece of the ray lies inside that cell (every cell the
    ray passes is visited, in order, and no other). The ray is the one the traversal defines: direction
    components below ``DIR_EPS`` are exactly 0 (a ray starting on a grid line then runs along it)."""
    g = np.zeros((50, 50), np.uint8)
    dx, dy = math.cos(ang), math.sin(ang)
    cells, ts, kind, _, _, _ = _trace(g, u0 + 15, v0 + 15, dx, dy, max_t)
    dx, dy = (0.0 if abs(d) < DIR_EPS else d for d in (dx, dy))
    assert kind == RAY_FREE
    # the start cell is always visited; its piece has length 0 only when the origin is on a grid line
    uu, vv = u0 + 15, v0 + 15
    on_line = uu == math.floor(uu) or vv == math.floor(vv)
    assert ts[0] == 0.0 and np.all(np.diff(ts[1:]) > 0) and (len(ts) < 2 or ts[1] > 0 or on_line)
    ends = np.append(ts[1:], max_t)
    assert ends[-1] >= ts[-1]
    for (r, c), a, b in zip(cells, ts, ends, strict=True):
        if b - a < 1e-9:  # zero-length piece where the segment starts or ends on a grid line
            continue
        m = 0.5 * (a + b)
        assert math.floor(uu + m * dx) == c and math.floor(vv + m * dy) == r
    steps = np.abs(np.diff(np.array(cells), axis=0))
    assert np.all(steps.max(axis=1) == 1)


_grid = st.integers(6, 18).flatmap(
    lambda n: st.tuples(st.lists(st.integers(0, 9), min_size=n * n, max_size=n * n), st.just(n))
)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    data=_grid,
    density=st.integers(0, 5),
    ou=st.floats(0, 1),
    ov=st.floats(0, 1),
    snap=st.sampled_from(["none", "centre", "corner"]),
    heading=st.floats(-math.pi, math.pi),
    snap45=st.booleans(),
    n_beams=st.integers(1, 60),
    fov=st.floats(0.1, 2 * math.pi),
    sigma=st.floats(0.0, 2.0),
    max_t=st.floats(1.0, 20.0),
    seed=st.integers(0, 2**31),
)
def test_numba_scan_equals_numpy_reference(
    data, density, ou, ov, snap, heading, snap45, n_beams, fov, sigma, max_t, seed
):
    values, n = data
    gt = (np.array(values, dtype=np.int64).reshape(n, n) < density).astype(np.uint8)
    gt = np.pad(gt, 1, constant_values=1)
    rng = np.random.default_rng(seed)
    u0 = 1 + ou * (n - 1e-9)
    v0 = 1 + ov * (n - 1e-9)
    if snap == "centre":
        u0, v0 = math.floor(u0) + 0.5, math.floor(v0) + 0.5
    elif snap == "corner":
        u0, v0 = float(round(u0)), float(round(v0))
    if snap45:
        heading = round(heading / (math.pi / 4)) * (math.pi / 4)
        fov = math.pi
        n_beams = 9  # every 22.5 degrees: exact diagonals included
    ang = heading + np.linspace(-fov / 2, fov / 2, n_beams)
    ca, sa = np.cos(ang), np.sin(ang)
    noise = rng.normal(0.0, sigma, n_beams)
    reach = rng.random(gt.shape) < 0.8
    b0 = rng.choice(np.array([FREE, OCCUPIED, UNKNOWN], np.uint8), size=gt.shape, p=[0.1, 0.1, 0.8])
    b0[(gt == 1) & (b0 == FREE)] = UNKNOWN
    b0[(gt == 0) & (b0 == OCCUPIED)] = UNKNOWN
    outs = []
    for fn in (scan_numba, scan_numpy):
        belief = b0.copy()
        rng_out = np.zeros(n_beams)
        hit = np.zeros(n_beams, dtype=bool)
        counts = fn(gt, belief, reach, u0, v0, ca, sa, noise, max_t, rng_out, hit)
        outs.append((belief, rng_out, hit, tuple(int(c) for c in counts)))
    (b1, r1, h1, c1), (b2, r2, h2, c2) = outs
    assert np.array_equal(b1, b2)
    assert np.array_equal(r1, r2) and np.array_equal(h1, h2)
    assert c1 == c2
    assert c1[0] == int(((b1 == FREE) & (b0 == UNKNOWN)).sum())
    assert c1[1] == int(((b1 == OCCUPIED) & (b0 == UNKNOWN)).sum())
    assert c1[2] == int(((b1 == FREE) & (b0 == UNKNOWN) & reach).sum())
    # FREE only ever on free cells, OCCUPIED only on obstacles
    assert np.all(gt[b1 == FREE] == 0) and np.all(gt[b1 == OCCUPIED] == 1)
    # the one-beam segment checks agree as well
    for i in range(min(n_beams, 5)):
        assert segment_blocked_numba(gt, u0, v0, ca[i], sa[i], max_t / 4) == segment_blocked_numpy(
            gt, u0, v0, ca[i], sa[i], max_t / 4
        )


def test_numpy_trace_matches_numba_on_corner_case():
    g = np.zeros((6, 6), np.uint8)
    g[0, 1] = g[1, 0] = 1
    d = math.sqrt(0.5)
    res = trace_rays_numpy(g, 0.5, 0.5, np.array([d]), np.array([d]), 4.0)
    assert res[3][0] == RAY_CORNER and {(res[5][0], res[6][0]), (res[7][0], res[8][0])} == {(0, 1), (1, 0)}


def test_noise_shortens_and_never_passes_the_wall():
    g = np.zeros((3, 30), np.uint8)
    g[:, 10] = 1
    gt = np.pad(g, 1, constant_values=1)
    reach = np.ones(gt.shape, bool)
    for noise, last_free in [(0.0, 9), (-3.2, 6), (+50.0, 9)]:
        belief = np.full(gt.shape, UNKNOWN, np.uint8)
        out_r, out_h = np.zeros(1), np.zeros(1, bool)
        scan_numba(
            gt,
            belief,
            reach,
            1.5,
            2.5,
            np.array([1.0]),
            np.array([0.0]),
            np.array([noise]),
            25.0,
            out_r,
            out_h,
        )
        free_cols = np.flatnonzero(belief[2] == FREE)
        assert free_cols.min() == 1 and free_cols.max() == last_free + 1
        assert belief[2, 11] == OCCUPIED and out_h[0]
        assert out_r[0] == pytest.approx(9.5 + noise)
    # out of range: no hit, nothing marked occupied, free up to the range
    belief = np.full(gt.shape, UNKNOWN, np.uint8)
    out_r, out_h = np.zeros(1), np.zeros(1, bool)
    one, zero = np.array([1.0]), np.array([0.0])
    scan_numba(gt, belief, reach, 1.5, 2.5, one, zero, zero, 4.0, out_r, out_h)
    assert not out_h[0] and (belief == OCCUPIED).sum() == 0
    assert np.flatnonzero(belief[2] == FREE).tolist() == [1, 2, 3, 4, 5]  # entered at 0, .5, 1.5, 2.5, 3.5


@settings(max_examples=60, deadline=None)
@given(n=st.integers(3, 20), seed=st.integers(0, 2**31), radius=st.floats(0.5, 4.0))
def test_dilate_disc_equals_scipy(n, seed, radius):
    mask = np.random.default_rng(seed).random((n, n + 3)) < 0.1
    structure = np.zeros((9, 9), bool)
    for dr, dc in zip(*disc_offsets(radius), strict=True):
        structure[4 + dr, 4 + dc] = True
    expected = ndimage.binary_dilation(mask, structure=structure)
    assert np.array_equal(dilate_disc(mask, radius), expected)


def test_disc_offsets_robot_radius():
    off = list(zip(*disc_offsets(2.4), strict=True))  # 0.15 m at 16 cells / m
    assert (
        len(off) == 21
        and {tuple(o) for o in off} >= {(2, 1), (1, 2), (0, 2)}
        and (2, 2) not in {tuple(o) for o in off}
    )


def test_label_components_corner_rule():
    checker = np.indices((4, 4)).sum(axis=0) % 2 == 0  # free cells touch only through blocked corners
    labels, sizes = label_components(checker)
    assert len(sizes) == 8 and np.all(sizes == 1)
    free = np.array([[1, 0, 0], [1, 1, 0], [0, 0, 1]], bool)  # (1,1)-(2,2): both corner sides blocked
    labels, sizes = label_components(free)
    assert sorted(sizes.tolist()) == [1, 3]
    free = np.array([[1, 0], [1, 1]], bool)
    free2 = np.array([[1, 0], [0, 1]], bool)
    assert len(label_components(free)[1]) == 1 and len(label_components(free2)[1]) == 2
    free3 = np.array([[1, 1], [0, 1]], bool)
    assert len(label_components(free3)[1]) == 1
    labels, _ = label_components(np.array([[1, 0, 1]], bool))
    assert labels.tolist() == [[0, -1, 1]]
