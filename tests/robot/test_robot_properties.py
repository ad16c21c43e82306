"""Property tests of the explorer on random partial maps: never a goal in an obstacle or in unknown
space, and "done" only when no frontier is reachable."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from robot_helpers import check_goal

from frontier4d.errors import PoseError
from frontier4d.mapping import build_state
from frontier4d.robot import Explorer, ExplorerConfig
from frontier4d.robot.explorer import CSPACE_MARGIN_CELLS, PAD_CELLS
from frontier4d.robot.grid import GridGeometry, classify, resample_belief


def _random_map(seed: int, res: float) -> tuple[np.ndarray, tuple[float, float, float]]:
    """A random partial map: walls and boxes in a 4-6 m square, known within a random radius of the
    robot (values as SLAM writes them: 0 free, 100 occupied, -1 unknown, a few greys), and a free pose."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 7) / res)
    g = np.zeros((n, n), dtype=np.int8)
    g[[0, -1], :] = 100
    g[:, [0, -1]] = 100
    for _ in range(int(rng.integers(2, 9))):
        r, c = rng.integers(0, n, 2)
        h, w = rng.integers(1, max(2, n // 4), 2)
        g[r : r + h, c : c + w] = 100
    grey = rng.random(g.shape) < 0.01
    g[grey] = rng.integers(26, 65, int(grey.sum()))
    free = np.argwhere(g == 0)
    rr, cc = free[rng.integers(len(free))]
    yy, xx = np.mgrid[0:n, 0:n]
    known = (yy - rr) ** 2 + (xx - cc) ** 2 <= (rng.uniform(0.8, 3.0) / res) ** 2
    known &= rng.random(g.shape) > 0.02  # speckle of unknown cells inside the known part
    g[~known] = -1
    g[rr, cc] = 0
    return g, ((cc + 0.5) * res, (rr + 0.5) * res, float(rng.uniform(-3, 3)))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    res=st.sampled_from([0.05, 0.0625, 0.1]),
    policy=st.sampled_from(["greedy", "stour"]),
    yaw=st.sampled_from([0.0, 0.4, -2.0]),
)
@example(seed=58065, res=0.05, policy="greedy", yaw=0.0)  # done where the full radius fits nowhere
def test_goal_never_in_an_obstacle_or_unknown_space(seed, res, policy, yaw):
    grid, pose = _random_map(seed, res)
    origin = (-3.0, 1.5, yaw)  # a map frame the grid is turned in
    geo = GridGeometry(res, origin, grid.shape)
    pose = (*geo.grid_to_map(np.array([pose[:2]]))[0], pose[2])
    ex = Explorer(ExplorerConfig(policy=policy))
    try:
        r = ex.update(grid, res, origin, pose)
    except PoseError as exc:  # the robot's disc fits nowhere near the drawn pose
        assert "fits on no known free cell" in str(exc)
        return
    if r.done:
        # done: no reachable frontier cell in the policy's C-space
        occ, free = classify(grid, 25, 65)
        belief = resample_belief(occ, free, res, 0.0625, PAD_CELLS)
        gx, gy = geo.map_to_grid(np.array([pose[:2]]))[0]
        rc = (int(gy / 0.0625) + PAD_CELLS, int(gx / 0.0625) + PAD_CELLS)
        # the policy's C-space as the explorer builds it: on a resampled grid, the radius less half a cell
        radius_m = 0.15 - (CSPACE_MARGIN_CELLS * 0.0625 if res != 0.0625 else 0.0)
        assert build_state(belief, rc, None, 0.0625, robot_radius_m=radius_m).n_frontier == 0
        assert r.goal is None and r.reason in ("explored", "no_reachable_frontier")
        return
    check_goal(r, grid, res, origin)
    # next to the frontier: an unknown cell of the robot's grid lies within goal_search_m + 2 policy cells
    occ, free = classify(grid, 25, 65)
    unknown = np.argwhere(~occ & ~free)
    gx, gy = geo.map_to_grid(np.array([r.goal[:2]]))[0]
    d = np.hypot((unknown[:, 1] + 0.5) * res - gx, (unknown[:, 0] + 0.5) * res - gy).min()
    assert d <= 0.5 + 2 * 0.0625 + res


def _resample_reference(grid, src, dst, free_t, occ_t):
    """Per target cell, the source cells whose square overlaps it by more than 1e-4 of a cell (loops)."""
    h, w = grid.shape
    oh, ow = int(np.ceil(h * src / dst - 1e-4)), int(np.ceil(w * src / dst - 1e-4))
    out = np.full((oh, ow), 2, dtype=np.uint8)
    for i in range(oh):
        for j in range(ow):
            rs = [
                r for r in range(h) if min((r + 1) * src, (i + 1) * dst) - max(r * src, i * dst) > 1e-4 * src
            ]
            cs = [
                c for c in range(w) if min((c + 1) * src, (j + 1) * dst) - max(c * src, j * dst) > 1e-4 * src
            ]
            v = grid[np.ix_(rs, cs)]
            if (v >= occ_t).any():
                out[i, j] = 1
            elif 2 * ((v >= 0) & (v <= free_t)).sum() > v.size:
                out[i, j] = 0
    return out


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    src=st.sampled_from([0.05, 0.03, 0.0625, 0.1, 0.025, float(np.float32(0.05))]),
    shape=st.tuples(st.integers(1, 23), st.integers(1, 23)),
)
def test_resample_grid_matches_the_reference(seed, src, shape):
    from frontier4d.robot.grid import count_cells, resample_grid

    rng = np.random.default_rng(seed)
    grid = rng.choice(np.array([-1, 0, 0, 0, 10, 50, 100], dtype=np.int8), size=shape)
    grid[:, : int(rng.integers(0, shape[1] + 1))] = -1  # an unknown side, as beyond a frontier
    got, n_free, n_occ = resample_grid(grid, src, 0.0625, 25, 65, 1, with_counts=True)
    want = _resample_reference(grid, src, 0.0625, 25, 65)
    assert np.array_equal(got[1:-1, 1:-1], want)
    assert (got[[0, -1], :] == 2).all() and (got[:, [0, -1]] == 2).all()
    assert (n_free, n_occ) == (int(((grid >= 0) & (grid <= 25)).sum()), int((grid >= 65).sum()))
    assert count_cells(grid, 25, 65) == (n_free, n_occ)
