"""``frontier4d next-goal`` on map_server maps saved mid-exploration, and its bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from robot_helpers import check_goal

from frontier4d.cli import main
from frontier4d.robot import Explorer, ExplorerConfig
from frontier4d.robot.mapfile import read_map_yaml, write_map_yaml


@pytest.fixture(scope="module")
def saved_map(snapshots, tmp_path_factory):
    """The snapshot after 3 decisions, saved as map_saver would (0.05 m, 205 unknown)."""
    s = snapshots[3]
    path = write_map_yaml(tmp_path_factory.mktemp("map") / "mid.yaml", s.grid, s.resolution_m, s.origin)
    return path, s


def test_map_file_round_trip(saved_map):
    path, s = saved_map
    grid, res, origin = read_map_yaml(path)
    assert res == pytest.approx(0.05) and origin == pytest.approx(s.origin)
    assert np.array_equal(grid, s.grid)
    assert set(np.unique(np.asarray(__import__("PIL.Image").Image.open(path.with_suffix(".pgm"))))) == {
        0,
        205,
        254,
    }


def test_next_goal_json(saved_map, capsys):
    path, s = saved_map
    pose = ",".join(f"{v:.6f}" for v in s.pose)
    assert main(["next-goal", str(path), f"--pose={pose}", "--policy", "greedy", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert list(d)[:4] == ["done", "goal", "path", "reason"]
    assert d["done"] is False and d["reason"] == "frontier" and set(d["goal"]) == {"x", "y", "yaw"}
    grid, res, origin = read_map_yaml(path)
    want = Explorer(ExplorerConfig(policy="greedy")).update(
        grid, res, origin, tuple(float(v) for v in pose.split(","))
    )
    assert (d["goal"]["x"], d["goal"]["y"], d["goal"]["yaw"]) == pytest.approx(want.goal)
    assert np.allclose(d["path"], want.path)
    check_goal(want, grid, res, origin)


def test_next_goal_done_json(tmp_path, closed_room, capsys):
    path = write_map_yaml(tmp_path / "room.yaml", closed_room, 0.05, (-1.0, -1.0, 0.0))
    assert main(["next-goal", str(path), "--pose=-0.4,-0.4,0", "--policy", "greedy", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["done"] is True and d["reason"] == "explored" and d["goal"] is None and d["path"] == []


def test_next_goal_on_a_real_map(data_dir, capsys):
    assert (
        main(["next-goal", str(data_dir / "real_slam/brsu-c069/map.yaml"), "--pose", "1,2,0", "--json"]) == 0
    )
    d = json.loads(capsys.readouterr().out)
    grid, res, origin = read_map_yaml(data_dir / "real_slam/brsu-c069/map.yaml")
    r = Explorer().update(grid, res, origin, (1.0, 2.0, 0.0))
    assert d["goal"]["x"] == pytest.approx(r.goal[0]) and d["reason"] == "frontier"


@pytest.mark.parametrize(
    "argv, rc, message",
    [
        (["--pose", "1,2"], 2, "argument --pose: expected X,Y,YAW"),
        (["--pose", "1,2,x"], 2, "argument --pose: expected X,Y,YAW"),
        (["--pose", "1,2,nan"], 2, "argument --pose: expected X,Y,YAW"),
        (["--pose", "1,2,0", "--policy", "nope"], 1, "unknown policy 'nope'"),
        (["--pose", "1,2,0", "--policy", "ptour"], 1, "cannot run on a robot"),
        (["--pose", "100,2,0"], 1, "is outside the map"),
        (["--pose", "1,2,0", "--option", "greedy.k=3", "--policy", "greedy"], 1, "has no option"),
    ],
)
def test_next_goal_bad_input_is_one_line(saved_map, capsys, argv, rc, message):
    path, _ = saved_map
    if rc == 2:  # a usage error: argparse exits
        with pytest.raises(SystemExit) as exc:
            main(["next-goal", str(path), *argv])
        assert exc.value.code == 2
    else:
        assert main(["next-goal", str(path), *argv]) == rc
    err = capsys.readouterr().err.strip().splitlines()
    assert message in err[-1] and err[-1].startswith("frontier4d: error:")


def test_next_goal_pose_inside_an_obstacle(tmp_path, closed_room, capsys):
    path = write_map_yaml(tmp_path / "room.yaml", closed_room, 0.05, (0.0, 0.0, 0.0))
    assert main(["next-goal", str(path), "--pose", "0.02,0.02,0"]) == 1
    assert "inside an obstacle" in capsys.readouterr().err


@pytest.mark.parametrize(
    "yaml_text, message",
    [
        ("image: m.pgm\n", "missing required key 'resolution'"),
        ("image: m.pgm\nresolution: -1\n", "resolution must be > 0"),
        ("image: nothere.pgm\nresolution: 0.05\n", "not found"),
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0]\n", "origin must be [x, y, yaw]"),
        ("[1, 2]\n", "not a map_server YAML"),
    ],
)
def test_bad_map_files(tmp_path, capsys, yaml_text, message):
    from PIL import Image

    Image.fromarray(np.full((10, 10), 254, dtype=np.uint8)).save(tmp_path / "m.pgm")
    (tmp_path / "bad.yaml").write_text(yaml_text)
    assert main(["next-goal", str(tmp_path / "bad.yaml"), "--pose", "0.2,0.2,0"]) == 1
    assert message in capsys.readouterr().err


def test_next_goal_with_a_policy_from_a_module(saved_map, tmp_path, capsys):
    """A user's policy file: it reads only the observation, so it runs on a robot unchanged."""
    mod = tmp_path / "far_policy.py"
    mod.write_text(
        "import numpy as np\n"
        "from frontier4d.policies import register_policy\n\n\n"
        "@register_policy('farthest_test')\n"
        "class Farthest:\n"
        "    name = 'farthest_test'\n\n"
        "    def reset(self, env=None, seed=None):\n"
        "        pass\n\n"
        "    def act(self, obs):\n"
        "        n = int(obs['frontier_mask'].sum())\n"
        "        return int(np.argmax(obs['points'][:n, 3]))\n"
    )
    path, s = saved_map
    pose = ",".join(f"{v:.6f}" for v in s.pose)
    argv = [
        "next-goal",
        str(path),
        f"--pose={pose}",
        "--policy-module",
        str(mod),
        "--policy",
        "farthest_test",
    ]
    from frontier4d.policies import registry as base

    try:
        assert main([*argv, "--json"]) == 0
    finally:  # other tests run every registered policy: leave none of ours behind
        base._REGISTRY.pop("farthest_test", None)
    far = json.loads(capsys.readouterr().out)
    assert main(["next-goal", str(path), f"--pose={pose}", "--policy", "greedy", "--json"]) == 0
    near = json.loads(capsys.readouterr().out)
    assert far["policy"] == "farthest_test" and len(far["path"]) > len(near["path"])
