"""Paired decision latency of the ``dgcnn`` policy: this checkout against a frozen copy of an earlier one.

The frozen copy (a ``src/frontier4d`` tree, e.g. of ``git worktree add /tmp/lat_base REV``) is imported
under another package name (``frontier4d_base``: its files copied to a scratch folder, their imports
renamed), so both versions run in one process on the very same states. Each episode is driven by this
checkout's env and ``dgcnn`` policy; at every decision

* the state: both versions' ``build_state`` on the env's own arguments (the new one's state is used),
* the policy: both versions' ``DGCNNPolicy.act`` on the same observation and env,
* the path the env then drives: both states' ``path_to`` the chosen goal,

each timed as thread CPU time (``time.thread_time``: the machine is shared), the two in alternating
order. Both must agree: the same points, cells, groups and distances, the same action and the same path,
at every decision (an AssertionError otherwise). Prints medians with the 10th / 90th percentiles per map
and overall, and the paired ratio new / old.

    .venv/bin/python experiments/latency_paired.py --base-src /tmp/lat_base/src \\
        --maps generated:0 generated:1 --trials 2 --seed 0

``--bench-reps N`` first times ``frontier4d bench net``'s state (a generated 256x256 plan, half known)
the same way, N alternating repetitions of each version's whole decision: build_state, then ``act`` with
that state bound (the previous goal: the nearest frontier cell, as the bench has it).
"""

from __future__ import annotations

import argparse
import importlib
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import torch

import frontier4d.env.explore as explore_mod
from frontier4d.config import EnvConfig
from frontier4d.evaluation.jobs import Backend, build_jobs, load_maps
from frontier4d.mapping import FrontierState
from frontier4d.policies import make_policy

BASE = "frontier4d_base"


def import_base(src: Path) -> object:
    """The package at ``src/frontier4d`` imported as :data:`BASE` (a renamed copy in a scratch folder)."""
    root = Path(tempfile.mkdtemp(prefix="lat_pkg_"))
    shutil.copytree(src / "frontier4d", root / BASE, ignore=shutil.ignore_patterns("__pycache__"))
    pat = re.compile(r"\bfrontier4d(?=[.\s]|$)", re.M)
    for f in (root / BASE).rglob("*.py"):
        f.write_text(pat.sub(BASE, f.read_text()))
    sys.path.insert(0, str(root))
    return importlib.import_module(BASE)


def same_state(a, b) -> None:
    for name in ("points", "cells", "frontier_group_of_point", "frontier_cells", "obstacle_cells"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.n_frontier == b.n_frontier and a.n_frontier_groups == b.n_frontier_groups
    assert np.array_equal(a.dist_window, b.dist_window), "dist_window"


def timed(fn, *args):
    """(``fn(*args)``, its thread CPU time in ms)."""
    t0 = time.thread_time()
    out = fn(*args)
    return out, (time.thread_time() - t0) * 1e3


def bench_state_pairs(reps: int) -> dict[str, list[float]]:
    """Paired CPU times of one whole decision of either version on the bench net state (module doc)."""
    out: dict[str, list[float]] = {"old": [], "new": []}
    sides = []
    for pkg in (BASE, "frontier4d"):
        bench = importlib.import_module(f"{pkg}.bench.net")
        sizes = importlib.import_module(f"{pkg}.env.explore").frontier_group_sizes
        policy = importlib.import_module(f"{pkg}.policies").make_policy("dgcnn")
        build, _, belief = bench._belief_state()
        st = build()
        obs = bench._obs(np.asarray(st.points, np.float32), int(st.n_frontier), sizes(st))
        goal = tuple(int(v) for v in st.cells[0])

        def decide(build=build, belief=belief, obs=obs, goal=goal, policy=policy):
            state = build()
            env = SimpleNamespace(belief=belief, state=state, last_goal_rc=goal)
            env.unwrapped, env.sim = env, env
            policy.reset(env)
            return policy.act(obs)

        sides.append(decide)
    old, new = sides
    assert old() == new(), "the two versions chose different actions on the bench state"
    for i in range(reps):
        order = ((old, "old"), (new, "new")) if i % 2 == 0 else ((new, "new"), (old, "old"))
        for fn, key in order:
            out[key].append(timed(fn)[1])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base-src", type=Path, required=True, help="the frozen copy's src folder")
    ap.add_argument("--maps", nargs="+", default=["generated:0", "generated:1"])
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--bench-reps", type=int, default=0, help="paired decisions on the bench net state")
    args = ap.parse_args()
    torch.set_num_threads(1)
    base = import_base(args.base_src)
    if args.bench_reps:
        pairs = bench_state_pairs(args.bench_reps)
        o, n = np.asarray(pairs["old"]), np.asarray(pairs["new"])
        print("bench net state, thread CPU ms per decision (build_state + act): median [p10, p90]")
        print(f"old {_q(o)}  new {_q(n)}  new/old (paired) {_q(n / o)}  ({len(o)} pairs)", flush=True)
    base_state = importlib.import_module(f"{BASE}.mapping.state").build_state
    base_policy = importlib.import_module(f"{BASE}.policies").make_policy("dgcnn")
    new_policy = make_policy("dgcnn")
    assert base is not None

    new_build = explore_mod.build_state
    keys = ("state_old", "state_new", "act_old", "act_new", "path_old", "path_new")
    rec: dict[str, list[float]] = {k: [] for k in keys}
    pending = [0.0, 0.0]  # the builds of the coming decision's state (a blacklist may rebuild it)
    flip = [False]
    states: dict[int, object] = {}  # id(new state) -> the old version's state of the same arguments
    new_path = FrontierState.path_to
    paths = [0.0, 0.0]

    def paired_path(self, row, col):
        old = states.get(id(self))
        if old is None:
            return new_path(self, row, col)
        if flip[0]:
            p_old, t_old = timed(lambda: old.path_to(row, col))
            p_new, t_new = timed(lambda: new_path(self, row, col))
        else:
            p_new, t_new = timed(lambda: new_path(self, row, col))
            p_old, t_old = timed(lambda: old.path_to(row, col))
        assert np.array_equal(p_old, p_new), "path"
        paths[0] += t_old
        paths[1] += t_new
        return p_new

    FrontierState.path_to = paired_path

    def paired_build(*a, **k):
        flip[0] = not flip[0]
        if flip[0]:
            old, t_old = timed(lambda: base_state(*a, **k))
            new, t_new = timed(lambda: new_build(*a, **k))
        else:
            new, t_new = timed(lambda: new_build(*a, **k))
            old, t_old = timed(lambda: base_state(*a, **k))
        same_state(old, new)
        states.clear()
        states[id(new)] = old
        pending[0] += t_old
        pending[1] += t_new
        return new

    explore_mod.build_state = paired_build
    cfg = EnvConfig()
    backend = Backend()
    entries = load_maps(args.maps, cfg, backend)
    jobs = build_jobs(entries, ["dgcnn"], args.trials, args.seed, cfg, backend)
    env = backend.make_env(cfg)
    per_map: dict[str, dict[str, list[float]]] = {}
    for job in jobs:
        occ = next(e.occ_map for e in entries if e.name == job.map_name)
        for v in rec.values():
            v.clear()
        pending[:] = [0.0, 0.0]
        obs, _ = env.reset(seed=job.env_seed, options={"map": occ, "start_pose": job.start_pose})
        base_policy.reset(env, seed=job.policy_seed)
        new_policy.reset(env, seed=job.policy_seed)
        done = False
        n = 0
        while not done and n < cfg.max_decisions:
            # the state of this decision was built (paired) by the last reset / step
            if n % 2 == 0:
                a_old, t_old = timed(base_policy.act, obs)
                a_new, t_new = timed(new_policy.act, obs)
            else:
                a_new, t_new = timed(new_policy.act, obs)
                a_old, t_old = timed(base_policy.act, obs)
            assert a_old == a_new, (job, n, a_old, a_new)
            rec["act_old"].append(t_old)
            rec["act_new"].append(t_new)
            rec["state_old"].append(pending[0])
            rec["state_new"].append(pending[1])
            pending[:] = [0.0, 0.0]
            paths[:] = [0.0, 0.0]
            obs, _, term, trunc, _ = env.step(a_new)
            rec["path_old"].append(paths[0])
            rec["path_new"].append(paths[1])
            done = term or trunc
            n += 1
        m = per_map.setdefault(job.map_name, {k: [] for k in rec})
        for key, v in rec.items():
            m[key].extend(v)
        print(f"{job.map_name} trial {job.trial}: {n} decisions, actions equal", flush=True)
    report(per_map)


def _q(x) -> str:
    """Median [10th, 90th percentile]."""
    x = np.asarray(x)
    return f"{np.median(x):6.2f} [{np.percentile(x, 10):6.2f}, {np.percentile(x, 90):6.2f}]"


def report(per_map: dict[str, dict[str, list[float]]]) -> None:
    q = _q

    rows = list(per_map.items())
    if len(rows) > 1:
        allv = {k: sum((m[k] for _, m in rows), []) for k in rows[0][1]}
        rows.append(("all", allv))
    print("\nthread CPU ms per decision: median [p10, p90]; decision = build_state + act")
    print(f"{'map':24s} {'n':>5s}  {'old decision':24s} {'new decision':24s} {'new/old (paired)':24s}")
    for name, m in rows:
        old = np.add(m["state_old"], m["act_old"])
        new = np.add(m["state_new"], m["act_new"])
        print(f"{name:24s} {len(old):5d}  {q(old)} {q(new)} {q(new / old)}")
    print("\nthe same with the path the env then drives (path_to the chosen goal)")
    for name, m in rows:
        old = np.add(m["state_old"], m["act_old"]) + m["path_old"]
        new = np.add(m["state_new"], m["act_new"]) + m["path_new"]
        print(f"{name:24s} {len(old):5d}  {q(old)} {q(new)} {q(new / old)}")
    for part in ("state", "act", "path"):
        print(f"\n{part}: {'map':19s} {'old':24s} {'new':24s} {'new/old (paired)':24s}")
        for name, m in rows:
            o, n = np.asarray(m[f"{part}_old"]), np.asarray(m[f"{part}_new"])
            ratio = q(n / o) if o.min() > 0 else "-"
            print(f"{'':7s}{name:19s} {q(o)} {q(n)} {ratio}")


if __name__ == "__main__":
    main()
