"""Experiment: which rollout teacher is worth its CPU? Full rollouts against truncated ones (the tour's
cost-to-go after ``H`` decisions) and gated ones (only the candidates within ``1 + gate`` of the least
first-visit tour length), each paired with ``stour`` from the same starts.

Usage (HouseExpo **train**-split maps, matched by a prefix of their file names):

    python experiments/rollout_variants.py --maps de905db7 bf8ba5b6 f841045c --seeds 0 1 \\
        --variants full h10 h10g2 fullg2

It prints one line per (map, seed, variant) and, per variant, the mean teacher / stour ratio with its
standard error and the mean CPU seconds per episode.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np

from frontier4d.cli.train import default_train_maps
from frontier4d.config import EnvConfig
from frontier4d.env import ExploreEnv
from frontier4d.learning.rollout_teacher import RolloutConfig, RolloutTeacher, base_episode, teacher_episode
from frontier4d.maps import load_map

VARIANTS = {
    "full": RolloutConfig(),
    "fullg2": RolloutConfig(gate=0.2),
    "h5": RolloutConfig(reuse_base=False, horizon=5),
    "h10": RolloutConfig(reuse_base=False, horizon=10),
    "h10g2": RolloutConfig(reuse_base=False, horizon=10, gate=0.2),
    "h20g2": RolloutConfig(reuse_base=False, horizon=20, gate=0.2),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--maps", nargs="+", required=True, help="prefixes of train-split map file names")
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    ap.add_argument(
        "--variants", nargs="+", default=["full", "h10", "h10g2", "fullg2"], choices=sorted(VARIANTS)
    )
    args = ap.parse_args()
    train = default_train_maps()
    picked = [m for p in args.maps for m in train if m.rsplit("/", 1)[-1].startswith(p)]
    if not picked:
        raise SystemExit("no train-split map matches --maps (is FRONTIER4D_DATA set?)")
    ec = dataclasses.replace(EnvConfig(), max_points=32768)
    ratios: dict[str, list[float]] = {v: [] for v in args.variants}
    cpu: dict[str, list[float]] = {v: [] for v in args.variants}
    for spec in picked:
        env = ExploreEnv(maps=[load_map(spec, meter2pixel=ec.sim.meter2pixel)], config=ec)
        name = spec.rsplit("/", 1)[-1][:8]
        for seed in args.seeds:
            base = base_episode(env, seed)
            for v in args.variants:
                c0 = time.process_time()
                got = teacher_episode(env, seed, RolloutTeacher(VARIANTS[v]))
                c = time.process_time() - c0
                r = got.path_at_goal_m / base if got.path_at_goal_m is not None and base else math.nan
                ratios[v].append(r)
                cpu[v].append(c)
                print(
                    f"{name} seed {seed} {v:7s} stour {base} m teacher {got.path_at_goal_m} m ratio {r:.3f} "
                    f"{got.rollouts} rollouts {c:.0f} s CPU",
                    flush=True,
                )
    for v in args.variants:
        r = np.array([x for x in ratios[v] if math.isfinite(x)])
        se = r.std(ddof=1) / math.sqrt(len(r)) if len(r) > 1 else math.nan
        print(
            f"{v:7s} teacher / stour {r.mean():.3f} (s.e. {se:.3f}, {len(r)} episodes), "
            f"{np.mean(cpu[v]):.1f} s CPU per episode"
        )


if __name__ == "__main__":
    main()
