"""The real-buildings step's maps and settings (eval.real_buildings)."""

from __future__ import annotations

from frontier4d.evaluation.real_buildings import SENSORS, real_building_maps, sensor_env


def test_maps_are_those_present(tmp_path):
    assert real_building_maps(tmp_path) == ()
    (tmp_path / "real_slam" / "brsu-c069").mkdir(parents=True)
    (tmp_path / "real_slam" / "brsu-c069" / "map.yaml").write_text("image: map.pgm\n")
    (tmp_path / "mit_basement_range_libc").mkdir()
    (tmp_path / "mit_basement_range_libc" / "basement_hallways_5cm.png").write_bytes(b"")
    (tmp_path / "kth_mapex" / "50052748").mkdir(parents=True)
    (tmp_path / "kth_mapex" / "50052751").mkdir(parents=True)  # a scalability floor, not in this step
    maps = real_building_maps(tmp_path)
    assert maps == (
        str(tmp_path / "real_slam/brsu-c069/map.yaml"),
        f"image:{tmp_path / 'mit_basement_range_libc/basement_hallways_5cm.png'}",
        str(tmp_path / "kth_mapex/50052748"),
    )


def test_each_sensor_runs_the_real_map_settings():
    names = [s[0] for s in SENSORS]
    assert names == ["paper_2m_180", "lidar_3.5m_360", "lidar_8m_360"]
    for _, fov, rng in SENSORS:
        cfg = sensor_env(fov, rng)
        assert (cfg.sim.laser_fov_deg, cfg.sim.laser_range_m) == (fov, rng)
        assert cfg.sim.explorable == "nearby" and cfg.nav.lattice_escape and cfg.state.sliver_max_cells > 0
        assert cfg.max_decisions == 6000 and cfg.max_points == 32768
