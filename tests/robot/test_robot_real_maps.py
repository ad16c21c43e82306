"""The explorer on maps a real robot's SLAM wrote (../shared/data/real_slam, 0.05 m, map_server files)."""

from __future__ import annotations

import numpy as np
import pytest
from robot_helpers import check_goal

from frontier4d.robot import Explorer, ExplorerConfig
from frontier4d.robot.mapfile import read_map_yaml


def _clear_pose(grid, res, origin, k=4):
    """The free cell nearest the map's free-space centroid whose (2k+1)^2 square is all free."""
    free = grid == 0
    ok = free.copy()
    for dr in range(-k, k + 1):
        for dc in range(-k, k + 1):
            ok &= np.roll(np.roll(free, dr, axis=0), dc, axis=1)
    cells = np.argwhere(ok)
    centre = np.argwhere(free).mean(axis=0)
    rr, cc = cells[np.argmin(((cells - centre) ** 2).sum(axis=1))]
    return (origin[0] + (cc + 0.5) * res, origin[1] + (rr + 0.5) * res, 0.0), (rr, cc)


@pytest.mark.parametrize("name", ["brsu-c069", "wrs20-arena"])
@pytest.mark.parametrize("policy", ["greedy", "stour", "dgcnn"])
def test_goal_on_a_real_slam_map_cut_mid_exploration(data_dir, name, policy):
    grid, res, origin = read_map_yaml(data_dir / "real_slam" / name / "map.yaml")
    assert res == 0.05 and set(np.unique(grid)) == {-1, 0, 100}
    pose, (rr, cc) = _clear_pose(grid, res, origin)
    yy, xx = np.mgrid[0 : grid.shape[0], 0 : grid.shape[1]]
    part = grid.copy()
    part[(yy - rr) ** 2 + (xx - cc) ** 2 > (2.5 / res) ** 2] = -1  # what the robot saw in its first 2.5 m
    r = Explorer(ExplorerConfig(policy=policy)).update(part, res, origin, pose)
    assert not r.done and r.reason == "frontier"
    check_goal(r, part, res, origin)
    whole = Explorer(ExplorerConfig(policy=policy)).update(grid, res, origin, pose)
    assert whole.explored_area_m2 == pytest.approx(np.count_nonzero(grid == 0) * res**2)
    if not whole.done:
        check_goal(whole, grid, res, origin)


@pytest.mark.parametrize(
    "res, image", [(0.05, "basement_hallways_5cm.png"), (0.1, "basement_hallways_10cm.png")]
)
def test_next_goal_on_a_real_basement_slam_map(data_dir, tmp_path, capsys, res, image):
    """range_libc's basement hallways, a SLAM map (205 unknown) at 5 cm and at 10 cm (resampled up)."""
    import json

    from frontier4d.cli import main

    yaml = tmp_path / "basement.yaml"
    yaml.write_text(
        f"image: {data_dir / 'mit_basement_range_libc' / image}\nresolution: {res}\n"
        "origin: [-30.0, -30.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    grid, r, origin = read_map_yaml(yaml)
    assert r == res and set(np.unique(grid)) == {-1, 0, 100}
    pose, _ = _clear_pose(grid, r, origin)
    assert main(["next-goal", str(yaml), f"--pose={pose[0]},{pose[1]},0", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["done"] is False and d["reason"] == "frontier"
    result = Explorer().update(grid, r, origin, pose)
    assert result.goal == pytest.approx((d["goal"]["x"], d["goal"]["y"], d["goal"]["yaw"]))
    check_goal(result, grid, r, origin)
    assert result.explored_area_m2 == pytest.approx(np.count_nonzero(grid == 0) * r * r)
