"""``frontier4d bench net``: Q-network forward / decision time and batched vs batch-1 training throughput.

The state comes from a generated 256x256 floor plan (``generate_floorplan(seed, (256, 256))``) with a
partially explored belief: free cells within the median geodesic distance of the start are known, plus
the walls touching them; the rest is unknown. ``build_state`` turns it into the 4D cloud (the same code
the environment runs). If the mapping / maps packages are missing, a contour-like synthetic cloud is used
and ``state_source`` says so. Everything runs on one CPU thread.

``decision_ms`` = build_state + observation -> compact (voxel) cloud and its spatial kNN graph
(``prepare_ms``) + forward pass, i.e. what one decision of the ``dgcnn`` policy costs (medians of wall
time; every ``*_cpu_ms`` is the process CPU time of the same calls, what a shared machine does not
inflate); ``build_state`` leaves the path to the chosen goal to the step that drives it
(:meth:`~frontier4d.mapping.FrontierState.path_to`); for a net with
``NetConfig.action_mask`` or ``NetConfig.tour_channel`` (cases ``group-dead-ends``,
``group-tour-dead-ends``, ``group-ctour-dead-ends`` and ``group-stour-dead-ends``, the channel of the
committed tour over 2 m pieces of the frontier groups) it includes what the policy
reads from the environment (``env_inputs_ms``: the dead-end mask and the tour channel,
:func:`frontier4d.policies.dgcnn.state_decision_inputs` on the same belief). Training: the same
default net and the same replayed clouds (stored graphs, packed batches), ``transitions per second`` of
the default batched update (one batch of 32) vs the paper's batch-1 updates; both run the same kernels.
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque

import numpy as np
import torch

from frontier4d.bench.timing import median_ms
from frontier4d.env.explore import frontier_group_sizes
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.learning.dqn import DQNConfig, DQNLearner
from frontier4d.mapping import build_state
from frontier4d.maps import generate_floorplan
from frontier4d.nets import CompactCloud, FrontierQNet, compact_from_obs, get_net_config, spatial_knn
from frontier4d.policies.dgcnn import reads_last_goal, state_decision_inputs


def _belief_state(seed: int = 3):

    occ = generate_floorplan(seed, size=(256, 256))
    gt = occ.grid
    free = gt == 0
    h, w = gt.shape
    rr, cc = np.nonzero(free)
    centre = np.argmin((rr - h / 2) ** 2 + (cc - w / 2) ** 2)
    start = (int(rr[centre]), int(cc[centre]))
    dist = np.full(gt.shape, -1, dtype=np.int64)
    dist[start] = 0
    q = deque([start])
    while q:
        r, c = q.popleft()
        for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            nr, nc = r + dr, c + dc
            if 0 <= nr < h and 0 <= nc < w and free[nr, nc] and dist[nr, nc] < 0:
                dist[nr, nc] = dist[r, c] + 1
                q.append((nr, nc))
    reach = dist >= 0
    known = reach & (dist <= np.median(dist[reach]))
    belief = np.full(gt.shape, UNKNOWN, dtype=np.uint8)
    belief[known] = FREE
    grown = known.copy()
    grown[1:] |= known[:-1]
    grown[:-1] |= known[1:]
    grown[:, 1:] |= grown[:, :-1].copy()
    grown[:, :-1] |= grown[:, 1:].copy()
    belief[grown & ~free] = OCCUPIED

    def build():
        return build_state(belief, start, None, occ.resolution_m)

    return build, float(known.sum() / reach.sum()), belief


def _synthetic_state(rng: np.random.Generator):
    """A contour-like cloud: points along the walls of a 16 m room grid plus an arc of frontier."""
    t = np.arange(0, 16, 1 / 16)
    walls = [np.c_[t, np.full_like(t, y)] for y in (0.0, 5.0, 10.0)]
    walls += [np.c_[np.full_like(t[:160], x), t[:160]] for x in (0.0, 6.0, 12.0)]
    obst = np.concatenate(walls)
    ang = np.linspace(0, np.pi, 300)
    front = np.c_[8 + 3 * np.cos(ang), 5 + 3 * np.sin(ang)]
    pts = np.zeros((len(front) + len(obst), 4), np.float32)
    pts[:, :2] = np.concatenate([front, obst])
    pts[: len(front), 2] = 1
    pts[:, 3] = np.linalg.norm(pts[:, :2] - [8, 5], axis=1) * 1.2 + rng.uniform(0, 0.5, len(pts))
    return pts, len(front)


def _obs(points: np.ndarray, nf: int, group_size: np.ndarray | None = None) -> dict:
    n = len(points)
    if group_size is None:  # the synthetic cloud: its frontier is one arc, one group
        group_size = np.r_[np.full(nf, float(nf), np.float32), np.zeros(n - nf, np.float32)]
    return {
        "points": points,
        "frontier_mask": np.r_[np.ones(nf, np.int8), np.zeros(n - nf, np.int8)],
        "valid_mask": np.ones(n, np.int8),
        "group_size": group_size,
    }


def _training(cloud, device: str, quick: bool, rng: np.random.Generator) -> dict:
    """Transitions per second of batch-32 updates vs batch-1 updates (default net, replayed clouds).

    Both go through the same code (packed clouds with stored graphs, numba max kernels): what differs is
    only the number of transitions per optimizer step.
    """

    cfg = get_net_config("default")
    lr = DQNLearner(cfg, DQNConfig(buffer_size=256, batch_size=32), seed=0, device=device)
    prev = None
    for _ in range(65):  # 64 transitions over 65 perturbed copies of the state
        keep = rng.random(cloud.n_points) > 0.1
        keep[0] = True
        nfk = int(keep[: cloud.n_frontier].sum())
        p = cloud.points[keep]
        c = CompactCloud(points=p, n_frontier=nfk, rows=np.arange(len(p)), graph=spatial_knn(p[:, :2], cfg.k))
        if prev is not None:
            lr.store(prev, int(rng.integers(prev.n_frontier)), float(rng.normal()), c, False, 0.99)
        prev = c
    sync = torch.cuda.synchronize if device == "cuda" else (lambda: None)

    def rate(batch: int, n_updates: int) -> float:
        lr.update_once(batch)
        sync()
        t0 = time.perf_counter()
        for _ in range(n_updates):
            lr.update_once(batch)
        sync()
        return n_updates * batch / (time.perf_counter() - t0)

    # interleaved, best of 2 rounds each: the machine may be shared
    batched, single = 0.0, 0.0
    for _ in range(1 if quick else 2):
        batched = max(batched, rate(32, 3 if quick else 8))
        single = max(single, rate(1, 32 if quick else 96))
    return {
        "device": device,
        "n_points": cloud.n_points,
        "mean_points": round(lr.buffer.mean_points(), 1),
        "batch_size": 32,
        "batched_transitions_per_s": round(batched, 2),
        "batch1_transitions_per_s": round(single, 2),
        "ratio": round(batched / single, 2),
        "batched_update_ms": round(32e3 / batched, 2),
        "batch1_update_ms": round(1e3 / single, 2),
    }


def run(quick: bool = False) -> dict:
    groups = None
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    try:
        build, explored, belief = _belief_state()
        st = build()
        points, nf = np.asarray(st.points, np.float32), int(st.n_frontier)

        groups = frontier_group_sizes(st)
        source = f"generate_floorplan(3, (256, 256)) + build_state, {explored:.0%} of the free space known"
        state_ms = median_ms(build, 3 if quick else 10, warm_up=True)

        def inputs_ms(cfg) -> tuple[float, float]:
            """The dead-end mask and / or tour channel of a net of ``cfg`` (agents.dgcnn.decision_inputs);
            a committed channel (``reads_last_goal``) as if the last goal were the nearest frontier cell."""
            goal = tuple(int(v) for v in st.cells[0]) if reads_last_goal(cfg) and nf else None
            reps = 3 if quick else 10
            return median_ms(
                lambda: state_decision_inputs(belief, st, cfg, prev_goal=goal), reps, warm_up=True
            )

        tour_cost = state_decision_inputs(belief, st, get_net_config("tour"))[1]
    except ImportError as exc:
        points, nf = _synthetic_state(rng)
        source = f"synthetic contour-like cloud (mapping/maps unavailable: {exc})"
        state_ms = inputs_ms = tour_cost = None
    obs = _obs(points, nf, groups)
    if tour_cost is not None:
        obs["tour_cost"] = np.r_[tour_cost, np.zeros(len(points) - nf, np.float32)]
    reps = 3 if quick else 15
    cases = []
    variants = [
        ("default", get_net_config("default")),
        ("group", get_net_config("group")),
        ("group-dead-ends", dataclasses.replace(get_net_config("group"), action_mask="dead_ends")),
        # the architecture of the weights shipped in sessions 8-9 (the named "tour" config) with its mask
        ("group-tour-dead-ends", dataclasses.replace(get_net_config("tour"), action_mask="dead_ends")),
        # the same net reading the committed tour's channel (the ctour channel)
        (
            "group-ctour-dead-ends",
            dataclasses.replace(get_net_config("tour-committed"), action_mask="dead_ends"),
        ),
        # the shipped policy: the same net reading the split committed tour's channel (the stour channel)
        (
            "group-stour-dead-ends",
            dataclasses.replace(get_net_config("tour-pieces"), action_mask="dead_ends"),
        ),
        ("paper", get_net_config("paper")),
        ("default-no-voxel", dataclasses.replace(get_net_config("default"), voxel_size_m=None)),
    ]
    for name, cfg in variants:
        if cfg.tour_feature and tour_cost is None:
            continue  # the synthetic cloud has no state to run the tour on
        torch.manual_seed(0)
        net = FrontierQNet(cfg).eval()
        cloud = net.cloud_from_obs(obs)
        batch = net.pack([cloud])

        def fwd(net=net, batch=batch):
            with torch.no_grad():
                net.forward_packed(batch)

        def prep(net=net):
            net.cloud_from_obs(obs)

        fwd_ms = median_ms(fwd, reps, warm_up=True)
        prep_ms = median_ms(prep, reps, warm_up=True)
        reads_env = cfg.masks_dead_ends or cfg.tour_feature
        extra_ms = (
            inputs_ms(cfg) if reads_env and inputs_ms is not None else (None if reads_env else (0.0, 0.0))
        )
        case = {"config": name, "n_points": cloud.n_points, "n_frontier": cloud.n_frontier}
        # wall-clock medians, then the same calls' process CPU medians (a shared machine inflates wall time)
        for i, suffix in ((0, "ms"), (1, "cpu_ms")):
            case[f"forward_{suffix}"] = round(fwd_ms[i], 3)
            case[f"prepare_{suffix}"] = round(prep_ms[i], 3)
            case[f"state_{suffix}"] = None if state_ms is None else round(state_ms[i], 3)
            case[f"env_inputs_{suffix}"] = None if extra_ms is None else round(extra_ms[i], 3)
            case[f"decision_{suffix}"] = (
                None if state_ms is None else round(state_ms[i] + extra_ms[i] + prep_ms[i] + fwd_ms[i], 3)
            )
        cases.append(case)

    # training throughput: same net, same replayed clouds, batched vs batch-1
    cfg = get_net_config("default")
    cloud = compact_from_obs(obs, cfg.voxel_size_m, k=cfg.k)
    training = _training(cloud, "cpu", quick, rng)
    training_cuda = _training(cloud, "cuda", quick, rng) if torch.cuda.is_available() else None
    torch.set_num_threads(threads)
    return {
        "benchmark": "net",
        "state_source": source,
        "threads": 1,
        "cases": cases,
        "training": training,
        "training_cuda": training_cuda,
        "targets": {"decision_ms_default_max": 25.0, "training_ratio_min": 10.0},
    }
