"""Seeds of one evaluation trial, derived only from (run seed, map name, trial index).

The paper (Sec. V-B) compares every method "100 times with the same randomly initialized robot start
locations" on each test map. Here trial ``t`` on map ``m`` of a run with seed ``S`` draws its start pose,
its environment reset seed (laser noise) and its policy seed from ``SeedSequence([S, crc32(m), t, k])``
with ``k = 0, 1, 2``. None of them depends on the policy, on the other maps or trials of the run, on the
number of workers or on the order in which episodes run, so every policy faces the same starts and the
same sensor noise, and a resumed or extended run reproduces the episodes of the first.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from frontier4d.errors import ConfigError

_START, _ENV, _POLICY = 0, 1, 2


def derived_seed(*key: int) -> int:
    """A 32-bit seed drawn from ``SeedSequence(key)`` (non-negative integers): every seed of a run,
    evaluation and training alike, comes from its run seed and the indices that name its use."""
    return int(np.random.SeedSequence([int(k) for k in key]).generate_state(1, dtype=np.uint32)[0])


def map_hash(map_name: str) -> int:
    """A stable 32-bit hash of a map name (``zlib.crc32`` of its UTF-8 bytes; Python's ``hash`` is salted)."""
    return zlib.crc32(map_name.encode("utf-8")) & 0xFFFFFFFF


@dataclass(frozen=True)
class TrialSeeds:
    """The three independent seeds of trial ``trial`` on ``map_name`` under run seed ``seed``."""

    seed: int
    map_name: str
    trial: int

    def _sequence(self, k: int) -> np.random.SeedSequence:
        return np.random.SeedSequence([self.seed, map_hash(self.map_name), self.trial, k])

    def start_rng(self) -> np.random.Generator:
        """Generator for drawing the start pose (a fresh one on every call, always the same stream)."""
        return np.random.default_rng(self._sequence(_START))

    @property
    def env_seed(self) -> int:
        """Seed passed to ``env.reset(seed=...)`` (laser noise and any other env randomness)."""
        return derived_seed(self.seed, map_hash(self.map_name), self.trial, _ENV)

    @property
    def policy_seed(self) -> int:
        """Seed passed to ``policy.reset(env, seed=...)`` (e.g. the random policy's choices)."""
        return derived_seed(self.seed, map_hash(self.map_name), self.trial, _POLICY)


def trial_seeds(seed: int, map_name: str, trial: int) -> TrialSeeds:
    """Validate and bundle the inputs of :class:`TrialSeeds`."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    if isinstance(trial, bool) or not isinstance(trial, (int, np.integer)) or trial < 0:
        raise ConfigError(f"trial must be a non-negative integer, got {trial!r}")
    return TrialSeeds(int(seed), str(map_name), int(trial))
