"""What a laser sees from a cell of the ground truth, and which free cells a robot can observe at all.

:func:`visibility_sets` gives, for a list of viewpoint cells, the cells a noise-free 360-degree scan
from each cell centre marks ``FREE`` under the simulator's marking rule (rays of
:func:`frontier4d.sim.raycast.trace_ray`, ``laser_resolution_deg`` apart, range ``laser_range_m``; a cell
entered before the true range becomes known). The oracle tour (:mod:`frontier4d.evaluation.oracle`) covers
these sets; :func:`observable_cells` takes their union over the whole reachable configuration space.

**Observable free cells** (``SimConfig.explorable = "observable"``): the free cells of the start's
ground-truth free component that a noise-free scan sees from *some* pose the robot's disc can reach
(the C-space component of the start cell), the robot turning in place so that every pose sees all
around. It is the part of a map a robot of this size and sensor can explore: real SLAM maps hold free
cells seen only through gaps narrower than the robot, behind furniture, or in pockets of a ragged wall,
which no exploration can make known, and the paper's definition (every free cell of the start's
component, ``"reachable"``) counts them.

Only the boundary cells of the reachable C-space (those with an 8-neighbour outside it) are used as
viewpoints, plus the C-space cells themselves (each is seen from itself): a segment from an inner
C-space cell to a cell outside the C-space leaves it through a boundary cell, from which the rest of the
segment is seen as well (up to the grid's discretisation of rays). The cost is therefore one scan per
boundary cell, not per C-space cell.

**Nearby observable cells** (``SimConfig.explorable = "nearby"``): the observable cells within
:data:`NEARBY_RADII` robot radii of a cell of the start's C-space component (:func:`nearby_cells`). A
long-range lidar sees, through a wall gap narrower than the robot, a wedge of the room behind it; only
the few poses on the wedge's axis see into it, and a frontier explorer, whose frontiers all lie in the
space the robot can enter, has no reason to visit them (on ``brsu-c069`` with a 360-degree 8 m lidar
such a wedge is 7% of the observable cells). Without the free space the robot's body cannot come near
(behind such gaps, deep under furniture), the explored ratio counts the rooms the robot can enter, as
far as its laser sees them.
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from collections import OrderedDict

import numba
import numpy as np

from frontier4d.config import SimConfig
from frontier4d.sim.raycast import RAY_CORNER, RAY_HIT, dilate_disc, trace_ray

NEARBY_RADII: float = 2.0
"""How near (in robot radii, cell centre to cell centre) a ``"nearby"`` explorable cell lies to a pose
the robot can reach: one radius is the robot's body, the second the corners and wall pockets next to
it."""


@numba.njit(cache=True)
def _visibility_pass(gt, reach_id, rows, cols, cos_a, sin_a, max_t, indptr, out, stamp):  # pragma: no cover
    """One pass over the viewpoints: count (``out`` of size 0) or write the distinct reachable cells each
    noise-free scan marks FREE, as compact ids (``reach_id``; -1 = not counted). After a counting pass
    ``stamp[id] > 0`` exactly for the ids some viewpoint sees (the union of the sets)."""
    cap = int(math.ceil(1.5 * max_t)) + 4
    buf_r = np.empty(cap, np.int64)
    buf_c = np.empty(cap, np.int64)
    buf_t = np.empty(cap, np.float64)
    write = out.shape[0] > 0
    for v in range(rows.shape[0]):
        u0 = cols[v] + 0.5
        v0 = rows[v] + 0.5
        k0 = indptr[v]
        n_set = 0
        for i in range(cos_a.shape[0]):
            n, kind, t_hit, _r1, _c1, _r2, _c2 = trace_ray(
                gt, u0, v0, cos_a[i], sin_a[i], max_t, buf_r, buf_c, buf_t
            )
            meas = t_hit if (kind == RAY_HIT or kind == RAY_CORNER) else max_t
            for k in range(n):
                if not buf_t[k] < meas:
                    break
                cid = reach_id[buf_r[k], buf_c[k]]
                if cid < 0 or stamp[cid] == v + 1:
                    continue
                stamp[cid] = v + 1
                if write:
                    out[k0 + n_set] = cid
                n_set += 1
        if not write:
            indptr[v + 1] = indptr[v] + n_set


def _scan_directions(sim_config: SimConfig) -> tuple[np.ndarray, np.ndarray, float]:
    n_beams = max(1, int(round(360.0 / sim_config.laser_resolution_deg)))
    ang = np.deg2rad(np.arange(n_beams) * (360.0 / n_beams))
    return np.cos(ang), np.sin(ang), sim_config.laser_range_m / sim_config.resolution_m


def _count_pass(gt, reach_id, cells, sim_config, n_ids) -> tuple[np.ndarray, np.ndarray]:
    cos_a, sin_a, max_t = _scan_directions(sim_config)
    rows = np.ascontiguousarray(cells[:, 0], dtype=np.int64)
    cols = np.ascontiguousarray(cells[:, 1], dtype=np.int64)
    gt = np.ascontiguousarray(gt, dtype=np.uint8)
    indptr = np.zeros(len(cells) + 1, dtype=np.int64)
    stamp = np.zeros(n_ids, dtype=np.int64)
    _visibility_pass(gt, reach_id, rows, cols, cos_a, sin_a, max_t, indptr, np.empty(0, np.int32), stamp)
    return indptr, stamp


def visibility_sets(
    gt: np.ndarray, reach_id: np.ndarray, cells: np.ndarray, sim_config: SimConfig, n_ids: int
) -> tuple[np.ndarray, np.ndarray]:
    """CSR ``(indptr, ids)`` of the visibility set of every viewpoint cell in ``cells`` (``int [V, 2]``,
    padded grid): the compact ids (``reach_id``) of the cells a noise-free 360-degree scan from the cell
    centre marks FREE (the simulator's marking rule, see :mod:`frontier4d.sim.raycast`)."""
    indptr, stamp = _count_pass(gt, reach_id, cells, sim_config, n_ids)
    ids = np.empty(int(indptr[-1]), dtype=np.int32)
    stamp[:] = 0
    if ids.size:
        cos_a, sin_a, max_t = _scan_directions(sim_config)
        rows = np.ascontiguousarray(cells[:, 0], dtype=np.int64)
        cols = np.ascontiguousarray(cells[:, 1], dtype=np.int64)
        gt = np.ascontiguousarray(gt, dtype=np.uint8)
        _visibility_pass(gt, reach_id, rows, cols, cos_a, sin_a, max_t, indptr, ids, stamp)
    return indptr, ids


def cspace_boundary(cspace: np.ndarray) -> np.ndarray:
    """``bool [H, W]``: the cells of ``cspace`` with an 8-neighbour outside it (or on the grid's edge)."""
    inner = np.zeros_like(cspace, dtype=bool)
    c = np.asarray(cspace, dtype=bool)
    inner[1:-1, 1:-1] = c[1:-1, 1:-1]
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr or dc:
                inner[1:-1, 1:-1] &= c[1 + dr : c.shape[0] - 1 + dr, 1 + dc : c.shape[1] - 1 + dc]
    return c & ~inner


def observable_cells(
    gt: np.ndarray, free_component: np.ndarray, cspace_component: np.ndarray, sim_config: SimConfig
) -> np.ndarray:
    """``bool [H, W]``: the cells of ``free_component`` (the start's ground-truth free component) a
    noise-free 360-degree scan of ``sim_config``'s laser marks FREE from some cell of
    ``cspace_component`` (the C-space cells the robot can reach), or that are such a cell (module
    docstring). ``gt`` is the (padded) ground truth, 1 = obstacle."""
    free = np.asarray(free_component, dtype=bool)
    cs = np.asarray(cspace_component, dtype=bool)
    n_ids = int(free.sum())
    reach_id = np.full(free.shape, -1, dtype=np.int32)
    reach_id[free] = np.arange(n_ids, dtype=np.int32)
    view = np.argwhere(cspace_boundary(cs))
    _, stamp = _count_pass(gt, reach_id, view, sim_config, n_ids)
    seen = np.zeros(free.shape, dtype=bool)
    seen[free] = stamp > 0
    return free & (seen | cs)


def nearby_cells(
    observable: np.ndarray, cspace_component: np.ndarray, robot_radius_cells: float
) -> np.ndarray:
    """``bool [H, W]``: the cells of ``observable`` whose centre lies within :data:`NEARBY_RADII` robot
    radii (``robot_radius_cells``, cells) of a cell of ``cspace_component`` (module docstring)."""
    near = dilate_disc(np.asarray(cspace_component, dtype=bool), NEARBY_RADII * float(robot_radius_cells))
    return np.asarray(observable, dtype=bool) & near


_CACHE: OrderedDict[tuple, np.ndarray] = OrderedDict()
_CACHE_SIZE = 16


def cached_observable_cells(
    gt: np.ndarray, free_component: np.ndarray, cspace_component: np.ndarray, sim_config: SimConfig
) -> np.ndarray:
    """:func:`observable_cells` (``sim_config.explorable == "observable"``) or :func:`nearby_cells` of
    them (``"nearby"``), remembered for the last 16 (ground truth, component, laser, robot, definition)
    combinations, so the simulators an environment builds episode after episode on one map compute it
    once. The returned array is read-only."""
    nearby = sim_config.explorable == "nearby"
    key = (
        nearby,
        float(sim_config.robot_radius_m),
        gt.shape,
        zlib.crc32(np.ascontiguousarray(gt, dtype=np.uint8).tobytes()),
        zlib.crc32(np.packbits(cspace_component).tobytes()),
        zlib.crc32(np.packbits(free_component).tobytes()),
        float(sim_config.laser_range_m),
        float(sim_config.laser_resolution_deg),
        float(sim_config.resolution_m),
    )
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        return hit
    if nearby:
        obs = cached_observable_cells(
            gt, free_component, cspace_component, dataclasses.replace(sim_config, explorable="observable")
        )
        out = nearby_cells(obs, cspace_component, sim_config.robot_radius_m / sim_config.resolution_m)
    else:
        out = observable_cells(gt, free_component, cspace_component, sim_config)
    out.flags.writeable = False
    _CACHE[key] = out
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return out
