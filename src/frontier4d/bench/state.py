"""``frontier4d bench state``: time to build the state X_t (C-space map + Algorithm 1 + contour split +
frontier groups + point cloud, :func:`frontier4d.mapping.build_state`) on one core, against the scipy
reference (:mod:`frontier4d.mapping.state_reference`) in the same run.

Belief maps: seeded generated floor plans (:func:`frontier4d.maps.generate_floorplan`, rooms and
corridors) padded with the simulator's one-cell obstacle ring; the ground truth is copied into the belief
inside a disc around a free cell near the map centre (radius 0.35 x the longer side) and everything else
is UNKNOWN, so the state has both frontier and obstacle points. Targets (issue): <= 5 ms at 256x256 and
time growing no faster than the number of reachable cells (``ms_per_mcell`` = ms per million reachable
cells should stay roughly flat). ``ms`` is the median wall-clock time, ``cpu_ms`` the median process CPU
time (the fair figure on a shared machine).
"""

from __future__ import annotations

import numpy as np

from frontier4d.bench.timing import machine_info, median_ms
from frontier4d.config import StateConfig
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.mapping import build_state
from frontier4d.mapping.state_reference import reference_state
from frontier4d.maps import generator

SIZES: tuple[tuple[int, int], ...] = ((256, 256), (531, 201), (1024, 1024), (2048, 2048))
RESOLUTION_M = 1.0 / 16.0
ROBOT_RADIUS_M = 0.15


def make_belief(shape: tuple[int, int], seed: int = 0) -> tuple[np.ndarray, tuple[int, int]]:
    """A part-known belief map of a generated floor plan and a start cell in its free space."""

    occ = generator.generate_floorplan(seed, size=shape)
    gt = np.pad(occ.grid, 1, constant_values=1)
    h, w = gt.shape
    free = np.argwhere(gt == 0)
    centre = np.array([h / 2.0, w / 2.0])
    start = free[int(np.argmin(((free - centre) ** 2).sum(axis=1)))]
    rr, cc = np.mgrid[0:h, 0:w]
    known = (rr - start[0]) ** 2 + (cc - start[1]) ** 2 <= (0.35 * max(h, w)) ** 2
    belief = np.full(gt.shape, UNKNOWN, dtype=np.uint8)
    belief[known & (gt == 0)] = FREE
    belief[known & (gt != 0)] = OCCUPIED
    return belief, (int(start[0]), int(start[1]))


def run(quick: bool = False) -> dict:
    """Benchmark figures as one JSON-serialisable dict (``{"cases": [...], ...}``)."""

    cfg = StateConfig()
    cases = []
    warm_belief, warm_start = make_belief((64, 64))
    build_state(warm_belief, warm_start, None, RESOLUTION_M, cfg, ROBOT_RADIUS_M)  # numba load / compile
    for shape in SIZES:
        belief, start = make_belief(shape)
        state = build_state(belief, start, None, RESOLUTION_M, cfg, ROBOT_RADIUS_M)
        cells = shape[0] * shape[1]
        repeats = (5 if quick else 30) if cells <= 300_000 else (2 if quick else 7)

        def ours(b=belief, s=start):
            return build_state(b, s, None, RESOLUTION_M, cfg, ROBOT_RADIUS_M)

        def ref(b=belief, s=start):
            return reference_state(b, s, RESOLUTION_M, ROBOT_RADIUS_M)

        ms, cpu_ms = median_ms(ours, repeats)
        ref_repeats = 1 if (quick or cells > 300_000) else 3
        ref_ms, ref_cpu_ms = median_ms(ref, ref_repeats)
        reach = state.reachable_cells
        cases.append(
            {
                "map": f"{shape[0]}x{shape[1]}",
                "belief_shape": list(belief.shape),
                "n_points": state.n_points,
                "n_frontier": state.n_frontier,
                "n_frontier_groups": state.n_frontier_groups,
                "reachable_cells": reach,
                "ms": round(ms, 3),
                "reference_ms": round(ref_ms, 3),
                "cpu_ms": round(cpu_ms, 3),
                "reference_cpu_ms": round(ref_cpu_ms, 3),
                "speedup": round(ref_ms / ms, 2) if ms > 0 else None,
                "ms_per_mcell": round(ms / (reach / 1e6), 2) if reach else None,
                "cpu_ms_per_mcell": round(cpu_ms / (reach / 1e6), 2) if reach else None,
                "repeats": repeats,
                "reference_repeats": ref_repeats,
            }
        )
    return {
        "benchmark": "state",
        "quick": bool(quick),
        "target_ms_256x256": 5.0,
        "threads": 1,
        "machine": machine_info(),
        "cases": cases,
    }
