"""Experiment: how much shorter is a one-step-lookahead *rollout* teacher than greedy? (issue 5)

At every decision the teacher takes the nearest frontier point of each of the ``K`` nearest frontier
groups and tries each one on a deep copy of the environment (same simulator state and noise stream).
From there it finishes the episode with greedy, and it picks the candidate whose rollout reaches 95%
with the shortest total path. This is the rollout algorithm (Bertsekas): it uses the true simulator to
look ahead, so it is a *privileged* teacher for demonstrations (DQfD), not a fair competitor. For a
deterministic system it is never worse than the greedy base policy.

Usage (a HouseExpo **train**-split map, so no test map is tuned on):

    python experiments/rollout_teacher.py MAP 0,1,2,3 3
    # MAP = <data>/houseexpo/png_100ppm/e81c3a0661a8d278515a7216069e6465.png

It prints, per reset seed, greedy's and the teacher's path at 95% and the teacher's wall time.
Measured on that map with K = 3 (session 2, shared 2-core VM): seed 0 greedy 71.7 m, rollout 68.7 m
(354 s); seed 1 greedy 95.4 m, rollout 71.1 m (371 s); seed 2 greedy 93.0 m, rollout 73.2 m (518 s).
That is 0.82x greedy over the three, at 6-9 min of CPU per episode. The teacher is promising and far
too slow as it stands.

Superseded by :mod:`frontier4d.learning.rollout_teacher` (the same algorithm over ``stour``, with
pruning, the base's total carried over, and a resumable label-collection job); kept as the record of
the greedy-base measurement above.
"""

from __future__ import annotations

import copy
import sys
import time

import numpy as np

from frontier4d.config import EnvConfig
from frontier4d.env import ExploreEnv
from frontier4d.policies.classic import GreedyPolicy

GREEDY = GreedyPolicy()


def finish_with_greedy(env: ExploreEnv, obs: dict, cap_m: float = np.inf) -> float:
    """Path at 95% when greedy finishes the episode from here (inf if it fails or passes ``cap_m``)."""
    base = env.unwrapped
    while True:
        if base._path_at_goal is not None:
            return base._path_at_goal
        if base.sim.path_length_m > cap_m or base.state.n_frontier == 0:
            return np.inf
        obs, _, terminated, truncated, info = env.step(GREEDY.act(obs))
        if terminated or truncated:
            return info["path_at_goal_m"] if info["path_at_goal_m"] is not None else np.inf


def candidates(env: ExploreEnv, k: int) -> list[int]:
    """The nearest frontier row of each of the ``k`` nearest frontier groups (by geodesic distance)."""
    st = env.unwrapped.state
    nf = st.n_frontier
    order = np.argsort(st.points[:nf, 3], kind="stable")
    best: dict[int, int] = {}
    for i in order:
        best.setdefault(int(st.frontier_group_of_point[i]), int(i))
    return list(best.values())[:k]


def rollout_episode(map_spec: str, seed: int, k: int = 3) -> tuple[float | None, int]:
    env = ExploreEnv(maps=[map_spec], config=EnvConfig())
    obs, _ = env.reset(seed=seed)
    n = 0
    while True:
        rows = candidates(env, k)
        a = rows[0]
        if len(rows) > 1:
            costs, best = [], np.inf
            for r in rows:
                trial = copy.deepcopy(env)
                o, *_ = trial.step(r)
                costs.append(finish_with_greedy(trial, o, best))
                best = min(best, costs[-1])
            a = rows[int(np.argmin(costs))]
        obs, _, terminated, truncated, info = env.step(a)
        n += 1
        if terminated or truncated:
            return info["path_at_goal_m"], n


def greedy_episode(map_spec: str, seed: int) -> float:
    env = ExploreEnv(maps=[map_spec], config=EnvConfig())
    obs, _ = env.reset(seed=seed)
    return finish_with_greedy(env, obs)


if __name__ == "__main__":
    spec, seeds = sys.argv[1], [int(s) for s in sys.argv[2].split(",")]
    k = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    for s in seeds:
        t0 = time.time()
        g = greedy_episode(spec, s)
        t1 = time.time()
        r, n = rollout_episode(spec, s, k)
        print(f"seed {s}: greedy {g:.1f} m, rollout {r:.1f} m ({time.time() - t1:.0f} s, {n} decisions)")
        sys.stdout.flush()
