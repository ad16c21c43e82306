"""``frontier4d bench robot``: time of one goal of the robot explorer (:class:`frontier4d.robot.Explorer`)
on a 100 x 100 m map at 0.05 m (2000 x 2000 cells) saved mid-exploration, on one core.

The map: a seeded generated floor plan of 1600 x 1600 cells at 1/16 m (rooms and corridors), known where
the robot's disc can reach within ``KNOWN_GEODESIC_M`` of the start near its centre (the free cells, and
the obstacle cells within two cells of them), unknown elsewhere, so the frontier is where that reach ends
in rooms and corridors, as after exploring half a building; then sampled at 0.05 m as a SLAM map
(:func:`frontier4d.robot.simmap.belief_to_occupancy`). Each case (a policy, the
robot at the frontier or at the start) is the median over ``repeats`` calls of a new decision (the
explorer is reset before each, so no call is a cheaper "committed" one; the first call, which compiles
and loads, is not counted), with ``torch.set_num_threads(1)``: ``ms`` wall-clock, ``cpu_ms`` process CPU
time (the fair one-core figure on a shared, loaded machine; ``load_average`` says how loaded it was);
``stages_cpu_ms`` splits one decision into its parts (reading the grid and resampling it, the state,
the policy, the goal checks and path). With the shared data, the same on a real SLAM map
(:data:`REAL_MAP`, pose ``"real_basement"``).
Target (issue 28): <= 200 ms for stour and dgcnn.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from scipy import ndimage

from frontier4d.bench.timing import machine_info
from frontier4d.grid import FREE, OCCUPIED, UNKNOWN
from frontier4d.mapping import geodesic_distances, walkable_map
from frontier4d.maps import data_dir, generate_floorplan
from frontier4d.robot import Explorer, ExplorerConfig
from frontier4d.robot.mapfile import read_map_yaml
from frontier4d.robot.simmap import belief_to_occupancy

SIDE_CELLS = 1600
"""The floor plan's side at 1/16 m (100 m)."""
KNOWN_GEODESIC_M = 45.0
"""How far (geodesic) from the start the map is known."""
ROS_RESOLUTION_M = 0.05
POLICIES = ("stour", "dgcnn", "greedy")
TARGET_MS = 200.0


def make_map(seed: int = 0, side_cells: int = SIDE_CELLS, known_m: float = KNOWN_GEODESIC_M):
    """``(grid int8 [H, W] at 0.05 m, origin, poses)`` of the benchmark map (module docstring); ``poses``:
    ``"at_frontier"`` (a free cell 2 m from the end of the known part, where a robot is after driving
    to its last goal) and ``"at_start"`` (the start near the map's centre, the frontier 45 m away all
    round: the worst case for the tour's distances)."""
    occ = generate_floorplan(seed, size=(side_cells, side_cells))
    res = occ.resolution_m
    gt = occ.grid
    truth = np.where(gt == 0, FREE, OCCUPIED).astype(np.uint8)
    walk = walkable_map(truth, 0.15 / res)
    cells = np.argwhere(walk)
    centre = np.array(gt.shape) / 2.0
    start = cells[int(np.argmin(((cells - centre) ** 2).sum(axis=1)))]
    dist = geodesic_distances(walk, (int(start[0]), int(start[1]))) * res
    seen = ndimage.binary_dilation(dist <= known_m, iterations=int(round(0.15 / res)) + 1)
    known_free = seen & (gt == 0)
    walls = ndimage.binary_dilation(known_free, iterations=2) & (gt != 0)
    belief = np.full(gt.shape, UNKNOWN, dtype=np.uint8)
    belief[known_free] = FREE
    belief[walls] = OCCUPIED
    grid = belief_to_occupancy(belief, res, ROS_RESOLUTION_M)
    origin = (-50.0, -50.0, 0.0)
    # where the robot is after driving to its last goal: near the frontier, 2 m inside the known part
    ring = np.argwhere(walk & (np.abs(dist - (known_m - 2.0)) < 0.1))
    edge = ring[int(np.random.default_rng(seed).integers(len(ring)))]
    poses = {}
    for name, (r, c) in (("at_frontier", edge), ("at_start", start)):
        poses[name] = (origin[0] + (c + 0.5) * res, origin[1] + (r + 0.5) * res, 0.0)
    return grid, origin, poses


REAL_MAP = ("mit_basement_range_libc", "basement_hallways_5cm.png")
"""A real SLAM map (range_libc's basement hallways, 1200 x 1200 cells at 0.05 m, 205 unknown) in the
shared data, timed too when present."""


def real_map():
    """``(grid, origin, poses)`` of :data:`REAL_MAP` (the robot on the free cell with a clear 0.45 m square
    nearest the free space's centroid), None without the shared data."""
    root = data_dir()
    image = None if root is None else Path(root, *REAL_MAP)
    if image is None or not image.is_file():
        return None
    with tempfile.TemporaryDirectory() as tmp:
        yaml = Path(tmp) / "basement.yaml"
        yaml.write_text(f"image: {image}\nresolution: {ROS_RESOLUTION_M}\norigin: [-30.0, -30.0, 0.0]\n")
        grid, res, origin = read_map_yaml(yaml)
    free = grid == 0
    clear = free.copy()
    for dr in range(-4, 5):
        for dc in range(-4, 5):
            clear &= np.roll(np.roll(free, dr, axis=0), dc, axis=1)
    cells = np.argwhere(clear)
    r, c = cells[np.argmin(((cells - np.argwhere(free).mean(axis=0)) ** 2).sum(axis=1))]
    return grid, origin, {"real_basement": (origin[0] + (c + 0.5) * res, origin[1] + (r + 0.5) * res, 0.0)}


def _decision_ms(explorer, grid, origin, pose, repeats: int) -> tuple[list[float], list[float], object]:
    """Wall and process-CPU milliseconds of ``repeats`` new decisions (reset before each)."""
    wall, cpu = [], []
    r = None
    for _ in range(repeats):
        explorer.reset()
        c0 = time.process_time()
        r = explorer.update(grid, ROS_RESOLUTION_M, origin, pose)
        cpu.append((time.process_time() - c0) * 1e3)
        wall.append(r.compute_ms)
    return wall, cpu, r


def run(quick: bool = False) -> dict:
    torch.set_num_threads(1)
    repeats = 3 if quick else 7
    grid, origin, poses = make_map()
    known = int(np.count_nonzero(grid >= 0))
    maps = [(grid, origin, poses)]
    real = real_map()
    if real is not None:
        maps.append(real)
    cases = []
    for policy in POLICIES:
        ex = Explorer(ExplorerConfig(policy=policy))
        for m in maps:
            cases.extend(_cases(ex, policy, *m, repeats))
    g0 = maps[0][0]
    return {
        "benchmark": "robot",
        "map": {
            "shape": list(g0.shape),
            "resolution_m": ROS_RESOLUTION_M,
            "known_fraction": round(known / g0.size, 3),
            "explored_area_m2": round(float(np.count_nonzero(g0 == 0)) * ROS_RESOLUTION_M**2, 1),
        },
        "real_map": None if real is None else "/".join(REAL_MAP),
        "target_ms": TARGET_MS,
        "repeats": repeats,
        "torch_threads": torch.get_num_threads(),
        "load_average": [round(v, 2) for v in os.getloadavg()],
        "timing": (
            f"ms: wall-clock, cpu_ms: process CPU time, each the median of {repeats} new decisions (the "
            "explorer reset before each) after a first call per case that compiles or loads the numba "
            "kernels and the policy (first_call_ms, not counted); the same map and poses for every policy"
        ),
        "cases": cases,
        "machine": machine_info(),
    }


def _cases(ex, policy: str, grid, origin, poses, repeats: int) -> list[dict]:
    """The cases of one explorer on one map, one per robot pose."""
    cases = []
    for where, pose in poses.items():
        first = ex.update(grid, ROS_RESOLUTION_M, origin, pose)  # compiles / loads: not counted
        wall, cpu, r = _decision_ms(ex, grid, origin, pose, repeats)
        committed = ex.update(grid, ROS_RESOLUTION_M, origin, pose)
        cases.append(
            {
                "policy": policy,
                "pose": where,
                "map_cells": int(grid.size),
                "ms": round(float(np.median(wall)), 1),
                "cpu_ms": round(float(np.median(cpu)), 1),
                "committed_ms": round(committed.compute_ms, 1),
                "first_call_ms": round(first.compute_ms, 1),
                "stages_cpu_ms": ex.stage_times(grid, ROS_RESOLUTION_M, origin, pose),
                "n_frontier_cells": r.n_frontier_cells,
                "reason": r.reason,
                "meets_target": bool(np.median(wall) <= TARGET_MS),
                "meets_target_cpu": bool(np.median(cpu) <= TARGET_MS),
            }
        )
    return cases
