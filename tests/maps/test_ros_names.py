"""ROS map_server maps get distinct names (issue 27: real buildings evaluated together)."""

from __future__ import annotations

from frontier4d.maps import load_map


def test_ros_maps_named_map_take_their_folder_name(tmp_path):
    """map_server maps are map.yaml in one folder per building: two of them must not share a name."""
    for building in ("lab", "hall"):
        d = tmp_path / building
        d.mkdir()
        (d / "map.pgm").write_bytes(b"P5\n4 4\n255\n" + bytes([254] * 16))
        (d / "map.yaml").write_text("image: map.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n")
    names = {load_map(str(tmp_path / b / "map.yaml")).name for b in ("lab", "hall")}
    assert names == {"lab", "hall"}
