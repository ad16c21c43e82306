"""``frontier4d replay`` on real ROS 1 and ROS 2 bags written with rosbags from simulator runs."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from frontier4d.cli import main
from frontier4d.errors import MapError
from frontier4d.robot import Explorer, ExplorerConfig
from frontier4d.robot.bags import read_map_updates, write_bag


def _rows(path):
    with (path / "goals.csv").open() as f:
        return list(csv.DictReader(f))


def _expected(snapshots, policy="greedy"):
    ex = Explorer(ExplorerConfig(policy=policy))
    return [ex.update(s.grid, s.resolution_m, s.origin, s.pose) for s in snapshots]


@pytest.mark.parametrize("ros, pose", [(1, "tf"), (2, "tf"), (1, "odom"), (2, "pose")])
def test_bag_round_trip(tmp_path, snapshots, ros, pose):
    bag = write_bag(tmp_path / ("run.bag" if ros == 1 else "run"), snapshots, ros=ros, pose=pose)
    ups = list(read_map_updates(bag, pose_topic=None if pose == "tf" else "/pose"))
    assert len(ups) == len(snapshots)
    for u, s in zip(ups, snapshots, strict=True):
        assert np.array_equal(u.grid, s.grid) and u.resolution_m == pytest.approx(s.resolution_m)
        assert u.origin == pytest.approx(s.origin) and u.pose == pytest.approx(s.pose, abs=1e-9)


@pytest.mark.parametrize("ros", [1, 2])
def test_replay_writes_the_goals_and_pictures(tmp_path, snapshots, ros, capsys):
    bag = write_bag(tmp_path / ("run.bag" if ros == 1 else "run"), snapshots, ros=ros)
    out = tmp_path / "out"
    assert main(["replay", str(bag), "--out", str(out), "--policy", "greedy"]) == 0
    assert f"replayed {len(snapshots)} map updates" in capsys.readouterr().out
    rows = _rows(out)
    want = _expected(snapshots)
    assert len(rows) == len(want)
    for row, w in zip(rows, want, strict=True):
        assert row["reason"] == w.reason and row["done"] == str(int(w.done)) and row["error"] == ""
        assert (float(row["goal_x"]), float(row["goal_y"]), float(row["goal_yaw"])) == pytest.approx(
            w.goal, abs=1e-4
        )
        assert float(row["ms"]) >= 0
    assert float(rows[0]["stamp"]) == pytest.approx(1.0)
    assert len(list((out / "frames").glob("update_*.png"))) == len(snapshots)


def test_replay_gif_with_a_pose_topic(tmp_path, snapshots):
    from PIL import Image

    bag = write_bag(tmp_path / "run", snapshots[:4], ros=2, pose="odom", pose_topic="/odom")
    out = tmp_path / "out"
    assert (
        main(["replay", str(bag), "--out", str(out), "--pose-topic", "/odom", "--gif", "--policy", "stour"])
        == 0
    )
    with Image.open(out / "replay.gif") as im:
        assert im.n_frames == 4
    assert not (out / "frames").exists()


def test_replay_records_a_refused_update_and_goes_on(tmp_path, snapshots):
    """A pose outside one map is an error row (the node logs it and waits for the next map)."""
    bad = [
        snapshots[1],
        type(snapshots[2])(snapshots[2].grid, 0.05, snapshots[2].origin, (500.0, 0.0, 0.0)),
        snapshots[3],
    ]
    bag = write_bag(tmp_path / "run.bag", bad, ros=1)
    out = tmp_path / "out"
    assert main(["replay", str(bag), "--out", str(out), "--policy", "greedy", "--no-pictures"]) == 0
    rows = _rows(out)
    assert [r["reason"] for r in rows][1] == "error" and "outside the map" in rows[1]["error"]
    assert rows[2]["reason"] in ("frontier", "committed")


def test_bad_bags_are_one_clear_error(tmp_path, snapshots, capsys):
    bag = write_bag(tmp_path / "run.bag", snapshots[:2], ros=1, pose="pose")
    cases = [
        (
            ["--map-topic", "/nomap", "--pose-topic", "/pose"],
            "the bag has no topic /nomap (--map-topic); its topics:",
        ),
        (
            ["--map-topic", "/pose", "--pose-topic", "/pose"],
            "topic /pose holds geometry_msgs/msg/PoseStamped, not nav_msgs/msg/OccupancyGrid",
        ),
        (
            ["--pose-topic", "/map"],
            "topic /map holds nav_msgs/msg/OccupancyGrid, not geometry_msgs/msg/PoseStamped",
        ),
        ([], "no --pose-topic given and the bag has no /tf"),
    ]
    for extra, message in cases:
        assert main(["replay", str(bag), "--out", str(tmp_path / "o"), *extra]) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err
    corrupt = tmp_path / "corrupt.bag"
    corrupt.write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 8)
    assert main(["replay", str(corrupt), "--out", str(tmp_path / "o")]) == 1
    assert "not a readable ROS 1 or ROS 2 bag" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "missing.bag"), "--out", str(tmp_path / "o")]) == 1
    assert "bag not found" in capsys.readouterr().err
    with pytest.raises(MapError, match="not a readable"):
        list(read_map_updates(tmp_path / "o"))  # a folder that is no rosbag2


def test_a_map_message_whose_data_does_not_match_its_size_is_an_error_row(tmp_path, snapshots):
    import numpy as np
    from rosbags.rosbag2 import Writer

    from frontier4d.robot.bags import _typestore

    ts = _typestore(2)
    T = ts.types
    good = write_bag(tmp_path / "good", snapshots[1:2], ros=2, pose="pose")
    ups = list(read_map_updates(good, pose_topic="/pose"))
    bag = tmp_path / "bad"
    with Writer(bag, version=9) as w:
        cm = w.add_connection("/map", "nav_msgs/msg/OccupancyGrid", typestore=ts)
        cp = w.add_connection("/pose", "geometry_msgs/msg/PoseStamped", typestore=ts)
        stamp = T["builtin_interfaces/msg/Time"](sec=1, nanosec=0)
        header = T["std_msgs/msg/Header"](stamp=stamp, frame_id="map")
        q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
        x, y, _ = ups[0].pose
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=q
        )
        w.write(
            cp, 1, ts.serialize_cdr(T["geometry_msgs/msg/PoseStamped"](header=header, pose=pose), cp.msgtype)
        )
        g = ups[0].grid
        for i, width in enumerate((g.shape[1] + 1, g.shape[1])):  # the first lies about its width
            origin = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=ups[0].origin[0], y=ups[0].origin[1], z=0.0),
                orientation=q,
            )
            info = T["nav_msgs/msg/MapMetaData"](
                map_load_time=stamp, resolution=0.05, width=width, height=g.shape[0], origin=origin
            )
            m = T["nav_msgs/msg/OccupancyGrid"](
                header=header, info=info, data=np.ascontiguousarray(g).reshape(-1)
            )
            w.write(cm, 2 + i, ts.serialize_cdr(m, cm.msgtype))
    out = tmp_path / "out"
    assert main(["replay", str(bag), "--out", str(out), "--pose-topic", "/pose", "--policy", "greedy"]) == 0
    rows = _rows(out)
    assert rows[0]["reason"] == "error" and "does not match its metadata" in rows[0]["error"]
    assert rows[1]["reason"] == "frontier"
    assert len(list((out / "frames").glob("*.png"))) == 1
