"""EnvConfig.sensor_randomization: another laser and robot radius every episode (issue 27, item 4)."""

from __future__ import annotations

import numpy as np

from frontier4d.config import ROBOT_RADIUS_RANGE_M, SENSORS, EnvConfig
from frontier4d.env.explore import ExploreEnv


def _sims(config: EnvConfig, seed: int, n: int = 6) -> list:
    env = ExploreEnv(maps=["generated:2:small"], config=config)
    out = []
    for k in range(n):
        env.reset(seed=seed + k)
        out.append(env.sim.config)
    return out


def test_off_by_default_every_episode_has_the_configured_sensor():
    cfg = EnvConfig()
    assert all(s == cfg.sim for s in _sims(cfg, 0, 2))


def test_draws_are_from_the_sensor_set_and_seeded():
    cfg = EnvConfig(sensor_randomization=True)
    sims = _sims(cfg, 10)
    assert sims == _sims(cfg, 10)  # the same seeds draw the same sensors
    fovs = {s.laser_fov_deg for s in sims}
    assert fovs <= {fov for _, fov, _, _ in SENSORS} and len(fovs) == 2
    for s in sims:
        lo, hi = ROBOT_RADIUS_RANGE_M
        assert lo <= s.robot_radius_m <= hi
        assert any(s.laser_fov_deg == fov and a <= s.laser_range_m <= b for _, fov, a, b in SENSORS)
    env = ExploreEnv(maps=["generated:2:small"], config=cfg)
    obs, info = env.reset(seed=3)
    obs, _, _, _, info = env.step(int(np.argmin(obs["points"][: info["n_frontier_points"], 3])))
    assert info["decisions"] == 1
