"""Classical frontier-selection baselines (paper Sec. V-B): random, greedy and the cost method.

All three read the frontier rows of the observation (``points[:n_frontier]``, columns x, y, b, d); the
cost method additionally reads the belief map of the bound environment for its information gain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from scipy.cluster.vq import kmeans2

from frontier4d.errors import ActionError, ConfigError
from frontier4d.grid import OCCUPIED, UNKNOWN
from frontier4d.policies.registry import register_policy
from frontier4d.sim.raycast import ray_capacity, trace_ray


def frontier_rows(obs: dict[str, np.ndarray]) -> np.ndarray:
    """The frontier points of an observation: ``float32 [n_frontier, 4]`` (x, y, b, d)."""
    nf = int(np.asarray(obs["frontier_mask"]).sum())
    if nf == 0:
        raise ActionError("the observation has no frontier point to choose")
    return np.asarray(obs["points"])[:nf]


@register_policy("random")
class RandomPolicy:
    """A uniformly random frontier point (the paper's "random method")."""

    name = "random"

    def __init__(self, seed: int | None = None):
        self._rng = np.random.default_rng(seed)

    def reset(self, env: Any = None, seed: int | None = None) -> None:
        if seed is not None:
            self._rng = np.random.default_rng(seed)

    def act(self, obs: dict[str, np.ndarray]) -> int:
        return int(self._rng.integers(len(frontier_rows(obs))))


@register_policy("greedy")
class GreedyPolicy:
    """Yamauchi (1997): the frontier point with the smallest geodesic distance (ties: lowest index)."""

    name = "greedy"

    def reset(self, env: Any = None, seed: int | None = None) -> None:
        pass

    def act(self, obs: dict[str, np.ndarray]) -> int:
        return int(np.argmin(frontier_rows(obs)[:, 3]))


@numba.njit(cache=True)
def _visible_unknown(blocked, unknown, r0, c0, range_cells, n_rays, buf_r, buf_c, buf_t):
    """Count distinct UNKNOWN cells a 360-degree scan from the centre of cell (r0, c0) would see.

    Rays use the simulator's exact grid traversal (:func:`frontier4d.sim.raycast.trace_ray`) and stop at
    belief-OCCUPIED cells; unknown cells do not stop them (optimistic, as in Gonzalez-Banos & Latombe's
    "area of the unknown space to be explored").
    """
    size = 2 * range_cells + 3
    seen = np.zeros((size, size), dtype=np.uint8)
    count = 0
    for k in range(n_rays):
        ang = 2.0 * math.pi * k / n_rays
        n = trace_ray(
            blocked, c0 + 0.5, r0 + 0.5, math.cos(ang), math.sin(ang), float(range_cells), buf_r, buf_c, buf_t
        )[0]
        for i in range(n):
            r = buf_r[i]
            c = buf_c[i]
            if unknown[r, c]:
                lr = r - r0 + range_cells + 1
                lc = c - c0 + range_cells + 1
                if 0 <= lr < size and 0 <= lc < size and seen[lr, lc] == 0:
                    seen[lr, lc] = 1
                    count += 1
    return count


def information_gain(
    belief: np.ndarray, cells: np.ndarray, range_cells: int, n_rays: int = 180
) -> np.ndarray:
    """Unknown cells visible from each cell in ``cells`` (``int [K, 2]``) within ``range_cells``."""
    blocked = np.ascontiguousarray(belief == OCCUPIED, dtype=np.uint8)
    unknown = np.ascontiguousarray(belief == UNKNOWN)
    cap = ray_capacity(float(range_cells))
    buf_r = np.empty(cap, dtype=np.int64)
    buf_c = np.empty(cap, dtype=np.int64)
    buf_t = np.empty(cap, dtype=np.float64)
    return np.array(
        [
            _visible_unknown(blocked, unknown, int(r), int(c), int(range_cells), n_rays, buf_r, buf_c, buf_t)
            for r, c in cells
        ],
        dtype=np.float64,
    )


@dataclass(frozen=True)
class CostConfig:
    """The cost method (Gonzalez-Banos & Latombe 2002; paper Eq. 6): cost = w*d + (1-w)*(1-g)."""

    weight: float = 0.5
    """w in Eq. 6 (paper: fixed to 0.5)."""
    points_per_cluster: int = 30
    """k = clip(max(ceil(n_frontier / points_per_cluster), n_groups), 1, min(k_max, n_frontier)) centres,
    so every frontier group can get a centre of its own."""
    k_max: int = 12
    """Upper bound on the number of frontier centres."""
    n_rays: int = 180
    """Rays of the information-gain scan (360 degrees)."""


def choose_by_cost(d: np.ndarray, g: np.ndarray, weight: float) -> tuple[int, np.ndarray]:
    """Eq. 6 on candidate centres: d and g normalised by their maxima over the candidates (so both lie in
    [0, 1]; a zero maximum gives 0); returns (argmin, costs)."""
    dn = d / d.max() if d.max() > 0 else np.zeros_like(d)
    gn = g / g.max() if g.max() > 0 else np.zeros_like(g)
    cost = weight * dn + (1.0 - weight) * (1.0 - gn)
    return int(np.argmin(cost)), cost


@register_policy("cost")
class CostPolicy:
    """The cost method: k-means frontier centres, information gain by ray casting, Eq. 6 with w = 0.5.

    * Frontier points (x, y in metres) are clustered with k-means (``scipy.cluster.vq.kmeans2``, k-means++
      init, seeded), k = clip(max(ceil(n / points_per_cluster), n_groups), 1, min(k_max, n)).
    * Each centre is snapped to its nearest frontier point, so the goal is reachable and has a geodesic
      distance d (from the Dijkstra field in the observation).
    * Information gain g = number of unknown cells a 360-degree scan of laser range from that cell would
      see on the current belief map (occupied cells block rays).
    * d and g are normalised by their maxima over the centres; the centre with the lowest
      ``w*d + (1-w)*(1-g)`` is chosen.
    """

    name = "cost"

    def __init__(
        self, weight: float | None = None, seed: int | None = None, config: CostConfig | None = None
    ):
        cfg = config or CostConfig()
        if weight is not None:
            cfg = CostConfig(**{**cfg.__dict__, "weight": float(weight)})
        if not 0.0 <= cfg.weight <= 1.0:
            raise ConfigError(f"cost weight must be in [0, 1], got {cfg.weight}")
        self.config = cfg
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        self._env = None

    def reset(self, env: Any = None, seed: int | None = None) -> None:
        self._env = env
        if seed is not None:
            self._seed = seed
        self._rng = np.random.default_rng(self._seed)

    def candidates(self, obs: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(indices of the candidate frontier rows, their distances d, their information gains g)."""
        if self._env is None:
            raise ConfigError("the cost policy needs reset(env) before act(): it reads the belief map")
        env = self._env.unwrapped
        pts = frontier_rows(obs).astype(np.float64)
        n = len(pts)
        n_groups = int(env.state.n_frontier_groups)
        k = max(1, math.ceil(n / self.config.points_per_cluster), n_groups)
        k = int(min(k, self.config.k_max, n))
        if k == 1:
            centres = pts[:, :2].mean(axis=0, keepdims=True)
        else:
            seed = int(self._rng.integers(2**31 - 1))
            centres, _ = kmeans2(pts[:, :2], k, minit="++", seed=seed)
        d2 = ((pts[None, :, :2] - centres[:, None, :]) ** 2).sum(axis=2)
        idx = np.unique(np.argmin(d2, axis=1))
        cells = env.state.cells[idx]
        range_cells = int(round(env.sim.config.laser_range_m / env.sim.resolution_m))
        g = information_gain(env.sim.belief, cells, range_cells, self.config.n_rays)
        return idx, pts[idx, 3], g

    def act(self, obs: dict[str, np.ndarray]) -> int:
        idx, d, g = self.candidates(obs)
        best, _ = choose_by_cost(d, g, self.config.weight)
        return int(idx[best])
