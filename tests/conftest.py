"""Shared fixtures. Tests that need ../shared/data use ``data_dir`` and skip cleanly without it; small
hand-made maps at the simulator resolution (1/16 m cells, 1 = obstacle) for the env and agent tests."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest
from hypothesis import settings

# Property tests draw the same examples on every run (a test run is reproducible, like everything else);
# HYPOTHESIS_PROFILE=explore draws new ones on each run, to look for new failures.
settings.register_profile("frontier4d", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "frontier4d"))

if TYPE_CHECKING:  # imported in the fixtures: a session that does not use them does not load them
    from frontier4d.env import ExploreEnv
    from frontier4d.maps import OccupancyMap

REPO = Path(__file__).resolve().parents[1]


def _find_data_dir() -> Path | None:
    env = os.environ.get("FRONTIER4D_DATA")
    candidates = [Path(env)] if env else []
    candidates.append(REPO.parent / "shared" / "data")
    for c in candidates:
        if c.is_dir():
            return c
    return None


def pytest_configure(config):
    """The interrupt tests (and the runs they start) need Python's SIGINT handler; a shell that starts
    pytest in the background (``pytest &``, ``nohup``) makes the process ignore SIGINT, so restore it."""
    import signal

    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_collection_modifyitems(config, items):
    """A test that uses the ``data_dir`` fixture is a ``data`` test (``-m "not data"`` deselects them all)."""
    for item in items:
        if "data_dir" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.data)


@pytest.fixture(scope="session")
def data_dir() -> Path:
    d = _find_data_dir()
    if d is None:
        pytest.skip("shared map data not available (set FRONTIER4D_DATA)")
    return d


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


@pytest.fixture
def two_rooms() -> OccupancyMap:
    """Two 2.5 m x 2.5 m rooms joined by a 1 m door (50 x 90 cells)."""
    from frontier4d.maps import OccupancyMap

    g = np.ones((50, 90), dtype=np.uint8)
    g[5:45, 5:45] = 0
    g[5:45, 49:85] = 0
    g[17:33, 45:49] = 0  # door
    return OccupancyMap(g, 1 / 16, name="two-rooms")


@pytest.fixture
def closet() -> OccupancyMap:
    """A 1 m x 1 m room (20 x 20 cells): the start rotation scan sees all of it."""
    from frontier4d.maps import OccupancyMap

    g = np.ones((20, 20), dtype=np.uint8)
    g[2:18, 2:18] = 0
    return OccupancyMap(g, 1 / 16, name="closet")


@pytest.fixture
def small_env(two_rooms: OccupancyMap) -> Callable[..., ExploreEnv]:
    """``small_env(**env_config_fields)``: a new ExploreEnv on :func:`two_rooms` with ``max_points=2048``."""
    from frontier4d.config import EnvConfig
    from frontier4d.env import ExploreEnv

    def make(**kw) -> ExploreEnv:
        return ExploreEnv(maps=[two_rooms], config=EnvConfig(max_points=2048, **kw))

    return make


@pytest.fixture(scope="session")
def dtour_env() -> Callable[[str, int, int], tuple[ExploreEnv, dict]]:
    """``dtour_env(spec, seed, decisions)``: (env, obs) after that many dtour decisions on ``spec`` from
    ``reset(seed=seed)``; a state deep in an episode, for the tests of what the policies and learners
    read off the environment."""
    from frontier4d.env import ExploreEnv
    from frontier4d.policies import make_policy

    def make(spec: str, seed: int, decisions: int) -> tuple[ExploreEnv, dict]:
        env = ExploreEnv(maps=[spec])
        obs, _ = env.reset(seed=seed)
        pol = make_policy("dtour")
        pol.reset(env)
        for _ in range(decisions):
            obs, *_ = env.step(pol.act(obs))
        return env, obs

    return make
