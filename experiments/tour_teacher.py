"""Experiment: a frontier-tour teacher (open TSP over frontier groups), against greedy. (issue 5)

At every decision: take the frontier groups of the state (8-connected components of frontier cells), drop
groups smaller than ``min_cells`` while bigger ones exist, keep the ``k`` nearest by geodesic distance,
represent each by its nearest cell, compute geodesic distances between the representatives (one Dijkstra
each on the walkable map), and solve the open travelling-salesman path from the robot through all of them
exactly (Held-Karp). Go to the first group of the tour. This is the global-tour idea of FUEL (Zhou et al.
2021) and TARE (Cao et al. 2021) on our frontier state; it reads only the belief (no privileged map).

Usage:

    python experiments/tour_teacher.py MAP[,MAP...] SEEDS [k] [min_cells]

It prints, per map and reset seed, greedy's and the tour's path at 95%.
"""

from __future__ import annotations

import sys
import time

import numba
import numpy as np

from frontier4d.agents.classic import GreedyPolicy
from frontier4d.config import EnvConfig
from frontier4d.env import ExploreEnv
from frontier4d.mapping.dijkstra import _DC, _DR, _dijkstra_kernel


@numba.njit(cache=True)
def open_tsp_first(d0: np.ndarray, dd: np.ndarray) -> tuple[int, float]:
    """Held-Karp for the open path robot -> all K nodes (any end). ``d0[i]`` robot->i, ``dd[i, j]`` i->j.
    Returns (first node of an optimal path, its cost)."""
    k = d0.shape[0]
    full = 1 << k
    cost = np.full((full, k), np.inf)
    first = np.full((full, k), -1, dtype=np.int64)
    for i in range(k):
        cost[1 << i, i] = d0[i]
        first[1 << i, i] = i
    for s in range(1, full):
        for j in range(k):
            c = cost[s, j]
            if c == np.inf:
                continue
            for n in range(k):
                if s & (1 << n):
                    continue
                t = s | (1 << n)
                nc = c + dd[j, n]
                if nc < cost[t, n]:
                    cost[t, n] = nc
                    first[t, n] = first[s, j]
    best = np.inf
    bi = 0
    for j in range(k):
        if cost[full - 1, j] < best:
            best = cost[full - 1, j]
            bi = first[full - 1, j]
    return bi, best


class TourPolicy:
    name = "tour"

    def __init__(self, k: int = 10, min_cells: int = 0):
        self.k = k
        self.min_cells = min_cells
        self._env = None

    def reset(self, env=None, seed=None):
        self._env = env

    def act(self, obs) -> int:
        st = self._env.unwrapped.state
        nf = st.n_frontier
        rows_g = st.frontier_group_of_point[:nf]
        d_rows = st.points[:nf, 3]
        groups = np.unique(rows_g)
        if len(groups) == 1:
            return int(np.argmin(d_rows))
        sizes = np.array([(st.frontier_groups == g).sum() for g in groups])
        # nearest row of each group
        reps = np.array([np.flatnonzero(rows_g == g)[np.argmin(d_rows[rows_g == g])] for g in groups])
        keep = sizes >= self.min_cells
        if keep.sum() == 0:
            keep[:] = True
        reps, sizes = reps[keep], sizes[keep]
        order = np.argsort(d_rows[reps], kind="stable")[: self.k]
        reps = reps[order]
        if len(reps) == 1:
            return int(reps[0])
        cells = st.cells[reps]
        h, w = st.walkable.shape
        walk = st.walkable
        m = len(reps)
        dd = np.zeros((m, m))
        for i in range(m):
            dist, _, _ = _dijkstra_kernel(walk, int(cells[i, 0] * w + cells[i, 1]), _DR, _DC)
            dd[i] = dist[cells[:, 0] * w + cells[:, 1]]
        dd = np.minimum(dd, dd.T) * st.resolution_m
        d0 = d_rows[reps].astype(np.float64)
        bi, _ = open_tsp_first(d0, dd)
        return int(reps[bi])


def run(policy, map_spec: str, seed: int) -> tuple[float | None, float]:
    env = ExploreEnv(maps=[map_spec], config=EnvConfig())
    obs, _ = env.reset(seed=seed)
    policy.reset(env, seed)
    t = time.perf_counter()
    while True:
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        if terminated or truncated:
            return info["path_at_goal_m"], time.perf_counter() - t


def main(argv: list[str]) -> None:
    maps = argv[0].split(",")
    seeds = [int(s) for s in argv[1].split(",")]
    k = int(argv[2]) if len(argv) > 2 else 10
    min_cells = int(argv[3]) if len(argv) > 3 else 0
    tot_g = tot_t = 0.0
    for mp in maps:
        for s in seeds:
            g, tg = run(GreedyPolicy(), mp, s)
            t, tt = run(TourPolicy(k, min_cells), mp, s)
            g = g if g is not None else np.nan
            t = t if t is not None else np.nan
            tot_g += g
            tot_t += t
            name = mp.split("/")[-1][:8]
            print(f"{name} seed {s}: greedy {g:.1f} m ({tg:.1f} s)  tour {t:.1f} m ({tt:.1f} s)")
            sys.stdout.flush()
    print(f"total greedy {tot_g:.1f}  tour {tot_t:.1f}  ratio {tot_t / tot_g:.3f}")


if __name__ == "__main__":
    main(sys.argv[1:])
