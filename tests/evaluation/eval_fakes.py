"""A tiny fake environment, maps and policies for testing the harness without the real simulator.

Module-level callables only: the harness pickles them by reference into spawn-ed workers (the test
folder is on ``sys.path`` under pytest, and spawn children inherit ``sys.path``).

Map names select behaviours: ``ok-*`` reaches 95%; ``dead-*`` runs out of frontiers at ~60%
(terminates without success); ``stuck-*`` never gains area (hits the decision limit); ``boom-*`` raises
inside ``step`` on the second decision.
"""

from __future__ import annotations

import math

import numpy as np

from frontier4d.errors import ConfigError, MapError
from frontier4d.evaluation import Backend
from frontier4d.maps.occupancy import OccupancyMap

INTERRUPT_AFTER: int | None = None  # raise KeyboardInterrupt at the reset of episode number N (in-process)
_resets = 0


def fake_resolve(specs: list[str]) -> list[str]:
    for s in specs:
        if s.startswith("missing"):
            raise MapError(f"{s}: no such map")
    return list(specs)


def fake_load_map(spec: str, meter2pixel: int) -> OccupancyMap:
    """``kind:N`` -> map ``kind-N``; a suffix ``#alias`` names the same map, ``#big`` a different grid."""
    base, _, variant = spec.partition("#")
    grid = np.zeros((9 if variant == "big" else 8, 10), dtype=np.uint8)
    grid[0, :] = grid[-1, :] = grid[:, 0] = grid[:, -1] = 1
    return OccupancyMap(grid=grid, resolution_m=1.0 / meter2pixel, name=base.replace(":", "-"), source=spec)


def fake_sample_start(occ_map: OccupancyMap, sim_config, rng: np.random.Generator):
    h, w = occ_map.shape
    r = occ_map.resolution_m
    return (
        float(rng.uniform(r, (w - 1) * r)),
        float(rng.uniform(r, (h - 1) * r)),
        float(rng.uniform(-math.pi, math.pi)),
    )


class FakePolicy:
    def __init__(self, name: str, scale: float = 1.0):
        self.name = name
        self.scale = scale
        self.rng = None

    def reset(self, env=None, seed=None):
        self.rng = np.random.default_rng(seed)

    def act(self, obs):
        n = int(np.asarray(obs["frontier_mask"]).sum())
        return 0 if self.name == "first" else int(self.rng.integers(n))


def fake_make_policy(name: str, kwargs: dict):
    if name not in ("first", "rand"):
        raise ConfigError(f"unknown policy {name!r}; available: first, rand")
    return FakePolicy(name, **kwargs)


class FakeEnv:
    """Each decision adds area depending on the action and on env-seeded noise, and moves the robot."""

    def __init__(self, config):
        self.config = config

    def reset(self, *, seed=None, options=None):
        global _resets
        _resets += 1
        if INTERRUPT_AFTER is not None and _resets > INTERRUPT_AFTER:
            raise KeyboardInterrupt
        self.rng = np.random.default_rng(seed)
        self.map = options["map"]
        self.pose = tuple(options["start_pose"])
        self.ratio, self.path, self.n, self.steps = 0.3, 0.0, 0, 0
        self.at_goal = None
        self.traj = [self.pose]
        self.decisions: list[tuple[float, float]] = []
        self.curve = [(0.0, self.ratio)]
        return self._obs(), self._info()

    def _obs(self):
        return {"frontier_mask": np.array([1, 1, 1, 0], dtype=np.int8)}

    def _info(self):
        return {
            "explored_ratio": self.ratio,
            "path_length_m": self.path,
            "decisions": self.n,
            "steps": self.steps,
            "collisions": 0,
            "trajectory": list(self.traj),
            "decision_points": list(self.decisions),
            "explored_curve": list(self.curve),
            "path_at_goal_m": self.at_goal,
            "map_name": self.map.name,
        }

    def step(self, action):
        name = self.map.name
        if name.startswith("boom") and self.n == 1:
            raise RuntimeError("kaboom\nsecond line")
        self.decisions.append(self.pose[:2])
        gain = 0.0 if name.startswith("stuck") else (0.08 + 0.05 * action) * self.rng.uniform(0.6, 1.0)
        dist = 1.0 + action + float(self.rng.uniform())
        for _ in range(3):  # three primitive steps per decision
            self.path += dist / 3
            self.ratio = min(1.0, self.ratio + gain / 3)
            self.steps += 1
            x, y, th = self.pose
            self.pose = (x + 0.01, y + 0.02 * action, th)
            self.traj.append(self.pose)
            self.curve.append((self.path, self.ratio))
            if self.at_goal is None and self.ratio >= self.config.explored_ratio_goal:
                self.at_goal = self.path
        self.n += 1
        terminated = self.ratio >= self.config.explored_ratio_goal
        if name.startswith("dead") and self.ratio >= 0.6:
            terminated = True
        return self._obs(), 0.0, terminated, False, self._info()


def fake_make_env(config):
    return FakeEnv(config)


BACKEND = Backend(
    make_env=fake_make_env,
    load_map=fake_load_map,
    resolve_specs=fake_resolve,
    sample_start=fake_sample_start,
    make_policy=fake_make_policy,
)
