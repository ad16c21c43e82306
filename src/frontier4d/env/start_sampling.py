"""Seeded start poses, shared by the environment and the evaluation harness."""

from __future__ import annotations

import numpy as np

from frontier4d.config import SimConfig
from frontier4d.errors import ConfigError
from frontier4d.maps import OccupancyMap
from frontier4d.sim import Simulator


def sample_start_pose(
    occ_map: OccupancyMap, sim_config: SimConfig, rng: np.random.Generator
) -> tuple[float, float, float]:
    """A collision-free start pose ``(x_m, y_m, theta_rad)`` in the map's metric frame, drawn from ``rng``
    exactly as :meth:`Simulator.reset` draws one (uniform over C-space-free cells of the largest
    component, heading uniform)."""
    if not isinstance(sim_config, SimConfig):
        raise ConfigError(f"sim_config must be a SimConfig, got {type(sim_config).__name__}")
    sim = Simulator(occ_map, SimConfig(**{**sim_config.__dict__, "start_rotation_scan": False}), rng)
    return sim.sim_to_map_pose(sim.reset())
