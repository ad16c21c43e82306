"""``frontier4d bench sim``: primitive simulator steps per second, numba kernels vs the numpy reference.

One primitive step = one command (forward / rotate) with its collision check and pose update, followed
by a laser scan at the paper's settings (Table 1: 180-degree FOV, 1-degree beams, 2 m range, 0.02 m noise)
and the belief update. Both backends run the same seeded command sequence on the same map, in one
process on one core; the figures are the best of a few repetitions.
"""

from __future__ import annotations

import time

import numpy as np

from frontier4d.config import SimConfig
from frontier4d.maps.occupancy import OccupancyMap
from frontier4d.sim import Simulator


def rooms_and_corridors(
    size: int,
    seed: int = 0,
    room_cells: int = 64,
    wall_cells: int = 2,
    corridor_cells: int = 20,
    door_cells: int = 14,
) -> OccupancyMap:
    """A ``size x size`` grid of square rooms with one door in every wall segment, crossed by a
    horizontal and a vertical corridor (1/16 m cells). Deterministic for a given ``seed``."""
    rng = np.random.default_rng(seed)
    g = np.zeros((size, size), dtype=np.uint8)
    lines = list(range(0, size, room_cells)) + [size - wall_cells]
    for p in lines:
        g[p : p + wall_cells, :] = 1
        g[:, p : p + wall_cells] = 1
    for i, a in enumerate(lines[:-1]):
        b = lines[i + 1]
        for p in lines[1:-1]:
            lo, hi = a + wall_cells + 2, b - door_cells - 2
            if hi <= lo:
                continue
            d = int(rng.integers(lo, hi))
            g[p : p + wall_cells, d : d + door_cells] = 0  # door in a horizontal wall
            d = int(rng.integers(lo, hi))
            g[d : d + door_cells, p : p + wall_cells] = 0  # door in a vertical wall
    mid = size // 2
    g[mid - corridor_cells // 2 : mid + corridor_cells // 2, wall_cells:-wall_cells] = 0
    g[wall_cells:-wall_cells, mid - corridor_cells // 2 : mid + corridor_cells // 2] = 0
    return OccupancyMap(g, 1.0 / 16, name=f"bench-rooms-{size}")


def _drive(sim: Simulator, actions: np.ndarray) -> float:
    """Issue the commands (0 = forward, 1 = rotate +1, 2 = rotate -1); returns the seconds taken."""
    fwd, rot = sim.forward, sim.rotate
    t0 = time.perf_counter()
    for a in actions:
        if a == 0:
            fwd()
        elif a == 1:
            rot(1)
        else:
            rot(-1)
    return time.perf_counter() - t0


def _steps_per_s(
    occ: OccupancyMap, backend: str, n_steps: int, repeats: int, seed: int
) -> tuple[float, Simulator]:
    cfg = SimConfig()
    actions = np.random.default_rng(seed + 1).choice(3, size=n_steps, p=[0.7, 0.15, 0.15])
    best = 0.0
    sim = None
    for _ in range(repeats):
        sim = Simulator(occ, cfg, np.random.default_rng(seed), backend=backend)
        sim.reset()
        dt = _drive(sim, actions)
        best = max(best, n_steps / dt)
    return best, sim  # type: ignore[return-value]


def run(quick: bool = False) -> dict:
    """Measure both backends on a 256x256 and a 1024x1024 rooms-and-corridors map.

    Returns ``{"cases": [{"map", "steps_per_s", "reference_steps_per_s", "ratio", ...}, ...]}``; also
    whether the two backends ended with identical belief maps (they must, for the same seed).
    """
    warm = rooms_and_corridors(64)
    _steps_per_s(warm, "numba", 50, 1, 0)  # compile / load the numba cache outside the timing
    n_fast, n_ref, repeats = (2000, 100, 1) if quick else (20000, 600, 3)
    cases = []
    for size in (256, 1024):
        occ = rooms_and_corridors(size)
        fast, sim_fast = _steps_per_s(occ, "numba", n_fast, repeats, seed=size)
        ref, sim_ref = _steps_per_s(occ, "numpy", n_ref, repeats, seed=size)
        check = Simulator(occ, SimConfig(), np.random.default_rng(size), backend="numba")
        check.reset()
        _drive(check, np.random.default_rng(size + 1).choice(3, size=n_ref, p=[0.7, 0.15, 0.15]))
        cases.append(
            {
                "map": f"{size}x{size}",
                "steps_per_s": round(fast, 1),
                "reference_steps_per_s": round(ref, 1),
                "ratio": round(fast / ref, 2),
                "n_steps": n_fast,
                "reference_n_steps": n_ref,
                "identical_belief": bool(np.array_equal(check.belief, sim_ref.belief)),
                "explored_ratio_after_fast_run": round(sim_fast.explored_ratio(), 4),
            }
        )
    return {"benchmark": "sim", "config": "paper Table 1 (SimConfig defaults)", "cases": cases}
