"""Time one team decision: the deciding robot's cloud (its state with the teammates marked) plus the team
planner's choice, over the decisions of seeded episodes.

``python -m frontier4d.team.bench --robots 4 --map generated:0 --policy team_tour --json`` (a 256 x 256
generated floor plan): each decision's cloud is built again outside the episode and timed with the
planner's ``act`` on it (the same computation the episode does), after a warm-up decision that compiles
the numba kernels, with one torch thread (as ``frontier4d evaluate`` runs episodes: a learned policy's
batch-1 forward gains nothing from more, and on a loaded machine their waiting costs several times the
work). Prints the median, mean, 95th percentile and maximum in milliseconds.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from typing import Any

import numpy as np

from frontier4d.config import EnvConfig
from frontier4d.evaluation.workers import one_torch_thread
from frontier4d.team.env import TeamConfig, TeamExploreEnv
from frontier4d.team.evaluate import team_option_kwargs
from frontier4d.team.planners import make_team_policy


def bench_team_decision(
    map_spec: str = "generated:0",
    robots: int = 4,
    policy: str = "team_tour",
    seed: int = 0,
    decisions: int = 200,
    policy_kwargs: dict | None = None,
) -> dict:
    """Times (ms) of ``decisions`` team decisions (cloud + planner) of seeded episodes (module docstring)."""
    env = TeamExploreEnv(maps=[map_spec], config=EnvConfig(), team=TeamConfig(robots=robots))
    pol = make_team_policy(policy, **(policy_kwargs or {}))
    with one_torch_thread():
        cloud_ms, plan_ms, cpu_ms, episode = _timed_decisions(env, pol, seed, decisions)
    total = np.asarray(cloud_ms) + np.asarray(plan_ms)

    def stats(a) -> dict:
        a = np.asarray(a)
        return {
            k: round(float(v), 3)
            for k, v in (
                ("median", np.median(a)),
                ("mean", a.mean()),
                ("p95", np.percentile(a, 95)),
                ("max", a.max()),
            )
        }

    return {
        "map": env.occ_map.name,
        "grid": list(env.occ_map.grid.shape),
        "robots": robots,
        "policy": policy,
        "decisions": len(total),
        "episodes_started": episode + 1,
        "decision_ms": stats(total),
        "cloud_ms": stats(cloud_ms),
        "planner_ms": stats(plan_ms),
        "cpu_ms": stats(cpu_ms),
        "load_average": [round(v, 2) for v in os.getloadavg()],
        "policy_kwargs": dict(policy_kwargs or {}),
        "machine": f"{platform.machine()} ({os.cpu_count()} cpus)",
    }


def _timed_decisions(env: TeamExploreEnv, pol: Any, seed: int, decisions: int) -> tuple:
    """(cloud ms, planner ms, process CPU ms of both, per decision; episodes ended) of ``decisions``
    decisions of seeded episodes, after a warm-up decision."""
    cloud_ms, plan_ms, cpu_ms = [], [], []
    episode = 0
    obs, _ = env.reset(seed=seed)
    pol.reset(env, seed=seed)
    pol.act(obs)  # warm-up: numba compilation
    while len(plan_ms) < decisions:
        r = env.current_robot
        c0 = time.process_time()
        t0 = time.perf_counter()
        env.state = env._build_state(r)
        t1 = time.perf_counter()
        action = pol.act(obs)
        t2 = time.perf_counter()
        cpu_ms.append(1e3 * (time.process_time() - c0))
        cloud_ms.append(1e3 * (t1 - t0))
        plan_ms.append(1e3 * (t2 - t1))
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            episode += 1
            obs, _ = env.reset(seed=seed + episode)
            pol.reset(env, seed=seed + episode)
    return cloud_ms, plan_ms, cpu_ms, episode


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m frontier4d.team.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--map", default="generated:0")
    p.add_argument("--robots", type=int, default=4)
    p.add_argument("--policy", default="team_tour")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--decisions", type=int, default=200)
    p.add_argument(
        "--option", action="append", default=[], metavar="NAME=VALUE", help="a policy option; repeatable"
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    a = p.parse_args(argv)
    kwargs = team_option_kwargs([a.policy], [f"{a.policy}.{o}" for o in a.option]).get(a.policy, {})
    out = bench_team_decision(a.map, a.robots, a.policy, a.seed, a.decisions, kwargs)
    if a.json:
        print(json.dumps(out))
    else:
        d = out["decision_ms"]
        print(
            f"{out['policy']}, {out['robots']} robots, {out['map']} {out['grid']}: one decision median "
            f"{d['median']} ms, mean {d['mean']}, p95 {d['p95']}, max {d['max']} "
            f"(CPU median {out['cpu_ms']['median']} ms, p95 {out['cpu_ms']['p95']}; {out['decisions']} "
            f"decisions, load average {out['load_average'][0]})"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
