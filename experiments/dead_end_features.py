"""Experiment: which belief-only features tell the frontier groups that hide nothing (issue 5)?

The privileged ``ptour`` skips the frontier groups behind which less than 1 m^2 (256 cells) of true free
space is unseen, and that takes the tour from 0.951x to 0.879x greedy's path on the validation houses.
This script rolls the fair discount-0.5 tour on HouseExpo **train** maps that are not validation maps,
and for every frontier group of at least 8 cells at every decision records the privileged label
(``group_hidden_areas < 256``) beside belief-only features:

* ``size``: the group's cell count;
* ``pocket``: :func:`~frontier4d.planning.deadends.group_pocket_bounds` with erosion 2 below 256 (a closed
  unknown pocket);
* ``unknown_frac``: :func:`~frontier4d.planning.deadends.group_unknown_fractions` (1 m windows).

It prints how large the closed groups are and the precision / recall of rules built on these features.

Usage (needs the data folder; about 3 min on the shared 2-core VM):

    python experiments/dead_end_features.py [N_MAPS=12] [MAX_DECISIONS=250]

Measured (session 7, 12 maps, 5,085 groups): groups of >= 40 cells are closed in 1.7% of the cases, groups
of 8-39 cells in 63%. The rule ``size < 40 and unknown_frac < 0.3`` closes 15.8% of the groups with
precision 0.998 and recall 0.776 (2 false closes); ``pocket`` alone finds 26% of the closed groups
(precision 0.971, 8 false closes), and both together 0.160 / 0.990 / 0.779. Those two rules became
``DeadEndRules`` and the ``dtour`` policy. Precision here is not the whole
story: a wall-adjacency rule with precision 0.98 on the same kind of data made the tour longer (0.978x
greedy against 0.951x), because its few false closes were groups hiding whole rooms.
"""

from __future__ import annotations

import sys

import numpy as np

from frontier4d.cli.train import default_train_maps
from frontier4d.env import ExploreEnv
from frontier4d.planning.deadends import group_cell_counts, group_pocket_bounds, group_unknown_fractions
from frontier4d.planning.tours import env_hidden_areas
from frontier4d.policies.tour import TourPolicy


def collect(maps: list[str], max_decisions: int) -> np.ndarray:
    """Rows ``(size, hidden, pocket_closed, unknown_frac)`` of every group of >= 8 cells."""
    env = ExploreEnv(maps=maps)
    pol = TourPolicy(discount=0.5)
    rows = []
    for ep, m in enumerate(maps):
        obs, _ = env.reset(seed=ep, options={"map": m})
        pol.reset(env)
        for _ in range(max_decisions):
            u = env.unwrapped
            st, belief = u.state, u.sim.belief
            sizes = group_cell_counts(st)
            hidden = env_hidden_areas(env)
            pocket = group_pocket_bounds(belief, st, 2) < 256
            frac = group_unknown_fractions(belief, st, 16)
            for g in np.flatnonzero(sizes >= 8):
                rows.append((sizes[g], hidden[g], pocket[g], frac[g]))
            obs, _, term, trunc, _ = env.step(pol.act(obs))
            if term or trunc:
                break
        print(f"{m}: {len(rows)} groups so far", flush=True)
    return np.array(rows, dtype=float)


def report(name: str, pred: np.ndarray, closed: np.ndarray) -> None:
    tp, fp = int((pred & closed).sum()), int((pred & ~closed).sum())
    print(
        f"{name:32s} closes {pred.mean():.3f}  precision {tp / max(int(pred.sum()), 1):.3f}  "
        f"recall {tp / max(int(closed.sum()), 1):.3f}  false closes {fp}"
    )


def main(argv: list[str]) -> int:
    n_maps = int(argv[0]) if argv else 12
    max_decisions = int(argv[1]) if len(argv) > 1 else 250
    maps = [m for m in default_train_maps() if m.endswith(".png")][30 : 30 + n_maps]  # not validation maps
    r = collect(maps, max_decisions)
    size, closed, pocket, frac = r[:, 0], r[:, 1] < 256, r[:, 2] > 0, r[:, 3]
    small = size < 40
    print(
        f"{len(r)} groups; closed: {closed.mean():.3f} overall, {closed[small].mean():.3f} of the "
        f"< 40-cell ones, {closed[~small].mean():.3f} of the others"
    )
    report("pocket (erosion 2)", pocket, closed)
    for cut in (24, 40, 64):
        for th in (0.2, 0.3, 0.35):
            report(f"size < {cut} & unknown_frac < {th}", (size < cut) & (frac < th), closed)
    report("pocket | (size < 40 & frac < 0.3)", pocket | (small & (frac < 0.3)), closed)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
