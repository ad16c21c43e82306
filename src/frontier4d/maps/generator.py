"""Seeded procedural floor plans: the built-in default map family (nothing to download).

Layouts are HouseExpo-like (paper Sec. V-A uses HouseExpo): a rectangular building split recursively
(binary space partition) into rooms of 2.5-6 m, large regions split by 1.2-2 m corridors, every split wall
pierced by at least one door 0.9-1.2 m wide (so a 0.15 m-radius robot passes), optional clutter boxes kept
0.5 m from walls and from each other. Because every split gets a door, the plan is connected by
construction; :func:`generate_floorplan` still verifies it on the robot's configuration space (free space
eroded by the robot disc) and fills whatever the disc cannot reach, so all free space is one traversable
component. All randomness comes from ``np.random.default_rng(seed)``: the same seed gives the same grid.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from frontier4d.errors import MapError
from frontier4d.maps.occupancy import ROBOT_RADIUS_M, OccupancyMap, check_map_size, check_meter2pixel

SIZES_M: dict[str, float] = {"small": 6.25, "medium": 16.0, "large": 32.0, "huge": 128.0}
"""Square building sizes in metres; at 16 px/m: small 100x100, medium 256x256, large 512x512,
huge 2048x2048 cells."""

WALL_M = 0.125
MIN_ROOM_M = 2.5
MAX_ROOM_M = 6.0
CORRIDOR_SPLIT_M = 10.0
DOOR_M = (0.9, 1.2)
MIN_DOOR_M = 0.8
CORRIDOR_M = (1.2, 2.0)


def parse_size(size: str | tuple[int, int], where: str = "size") -> str | tuple[int, int]:
    """``small|medium|large|huge`` or ``HxW`` / ``(H, W)`` cells; MapError otherwise."""
    if isinstance(size, str):
        s = size.strip().lower()
        if s in SIZES_M:
            return s
        if "x" in s:
            a, _, b = s.partition("x")
            if a.isdigit() and b.isdigit():
                return (int(a), int(b))
        raise MapError(f"{where}: unknown size {size!r} (small, medium, large, huge or HxW)")
    try:
        h, w = (int(v) for v in size)
    except (TypeError, ValueError):
        raise MapError(f"{where}: size must be a name or (H, W), got {size!r}") from None
    return (h, w)


def _disk(r: int) -> np.ndarray:
    y, x = np.ogrid[-r : r + 1, -r : r + 1]
    return x * x + y * y <= r * r


class _Plan:
    def __init__(self, h: int, w: int, m2p: float, rng: np.random.Generator) -> None:
        self.rng = rng
        self.m2p = m2p
        self.t = max(1, int(round(WALL_M * m2p)))
        self.min_room = max(3, int(round(MIN_ROOM_M * m2p)))
        self.max_room = int(round(MAX_ROOM_M * m2p))
        self.grid = np.ones((h, w), dtype=np.uint8)
        self.leaves: list[tuple[int, int, int, int]] = []
        self.links: list[tuple[int, int, int, int, int]] = []  # axis, wall0, lo, hi, n_doors

    def cells(self, m: float) -> int:
        return int(round(m * self.m2p))

    def split(self, r0: int, r1: int, c0: int, c1: int) -> None:
        """Partition the free rectangle rows [r0, r1) x cols [c0, c1) (an explicit stack, no recursion)."""
        stack = [(r0, r1, c0, c1)]
        rng, t = self.rng, self.t
        while stack:
            r0, r1, c0, c1 = stack.pop()
            hh, ww = r1 - r0, c1 - c0
            axis = 0 if hh > ww or (hh == ww and rng.random() < 0.5) else 1
            length = hh if axis == 0 else ww
            span = (c0, c1) if axis == 0 else (r0, r1)
            lo0 = r0 if axis == 0 else c0
            big = max(hh, ww) <= self.max_room and rng.random() < 0.35
            if length < 2 * self.min_room + t or big:
                self.leaves.append((r0, r1, c0, c1))
                continue
            wc = self.cells(rng.uniform(*CORRIDOR_M))
            if (
                length >= self.cells(CORRIDOR_SPLIT_M)
                and length >= 2 * self.min_room + wc + 2 * t
                and rng.random() < 0.6
            ):
                lo = lo0 + self.min_room
                hi = lo0 + length - self.min_room - wc - 2 * t
                p = int(rng.integers(lo, hi + 1))  # first wall row/col
                a_end, cor0, cor1, b0 = p, p + t, p + t + wc, p + 2 * t + wc
                n_doors = 1 + int((span[1] - span[0]) / (8.0 * self.m2p))
                self.links.append((axis, p, span[0], span[1], n_doors))
                self.links.append((axis, cor1, span[0], span[1], n_doors))
                if axis == 0:
                    self.grid[cor0:cor1, c0:c1] = 0
                    stack += [(r0, a_end, c0, c1), (b0, r1, c0, c1)]
                else:
                    self.grid[r0:r1, cor0:cor1] = 0
                    stack += [(r0, r1, c0, a_end), (r0, r1, b0, c1)]
            else:
                p = int(rng.integers(lo0 + self.min_room, lo0 + length - self.min_room - t + 1))
                self.links.append((axis, p, span[0], span[1], 1))
                if axis == 0:
                    stack += [(r0, p, c0, c1), (p + t, r1, c0, c1)]
                else:
                    stack += [(r0, r1, c0, p), (r0, r1, p + t, c1)]
        for r0, r1, c0, c1 in self.leaves:
            self.grid[r0:r1, c0:c1] = 0

    def doors(self) -> None:
        rng, t, g = self.rng, self.t, self.grid
        for axis, w0, lo, hi, n_doors in self.links:
            if axis == 0:
                ok = (g[w0 - 1, lo:hi] == 0) & (g[w0 + t, lo:hi] == 0)
            else:
                ok = (g[lo:hi, w0 - 1] == 0) & (g[lo:hi, w0 + t] == 0)
            cs = np.concatenate([[0], np.cumsum(ok)])
            for _ in range(n_doors):
                for width_m in (rng.uniform(*DOOR_M), MIN_DOOR_M):
                    dw = max(1, int(math.ceil(width_m * self.m2p)))
                    if dw > len(ok):
                        continue
                    starts = np.flatnonzero(cs[dw:] - cs[:-dw] == dw)
                    if starts.size:
                        s = lo + int(starts[rng.integers(starts.size)])
                        if axis == 0:
                            g[w0 : w0 + t, s : s + dw] = 0
                        else:
                            g[s : s + dw, w0 : w0 + t] = 0
                        break

    def clutter(self) -> None:
        rng, g = self.rng, self.grid
        margin = self.cells(0.5)
        for r0, r1, c0, c1 in self.leaves:
            if rng.random() >= 0.5:
                continue
            placed: list[tuple[int, int, int, int]] = []
            for _ in range(int(rng.integers(1, 4))):
                bh, bw = self.cells(rng.uniform(0.3, 0.8)), self.cells(rng.uniform(0.3, 0.8))
                rlo, rhi = r0 + margin, r1 - margin - bh
                clo, chi = c0 + margin, c1 - margin - bw
                if rhi <= rlo or chi <= clo:
                    continue
                br, bc = int(rng.integers(rlo, rhi + 1)), int(rng.integers(clo, chi + 1))
                if any(
                    br < pr1 + margin
                    and pr0 < br + bh + margin
                    and bc < pc1 + margin
                    and pc0 < bc + bw + margin
                    for pr0, pr1, pc0, pc1 in placed
                ):
                    continue
                placed.append((br, br + bh, bc, bc + bw))
                g[br : br + bh, bc : bc + bw] = 1


def ensure_traversable(grid: np.ndarray, robot_radius_cells: int) -> tuple[np.ndarray, int]:
    """Fill (as obstacle) every free cell the robot disc cannot reach from the main free region.

    The configuration space is the free space eroded by a disc of ``robot_radius_cells``; its largest
    4-connected component is where the robot centre can go. Free cells farther than ``radius + 2`` cells from
    it (the disc's sweep plus room corners) and free cells outside the largest remaining 4-connected free
    component become obstacle. Returns the new grid and the number of cells filled.
    """
    free = grid == 0
    cspace = ndimage.binary_erosion(free, structure=_disk(robot_radius_cells), border_value=0)
    lab, n = ndimage.label(cspace)
    if n == 0:
        raise MapError("generated map: the robot disc fits nowhere")
    if n > 1:
        main = lab == 1 + int(np.argmax(np.bincount(lab.ravel())[1:]))
    else:
        main = cspace
    reach = ndimage.binary_dilation(main, structure=_disk(robot_radius_cells + 2)) & free
    lab2, n2 = ndimage.label(reach)
    if n2 > 1:
        reach = lab2 == 1 + int(np.argmax(np.bincount(lab2.ravel())[1:]))
    out = np.where(reach, 0, 1).astype(np.uint8)
    return out, int(free.sum() - reach.sum())


def generate_floorplan(
    seed: int, size: str | tuple[int, int] = "medium", clutter: bool = False, meter2pixel: float = 16
) -> OccupancyMap:
    """A seeded HouseExpo-like floor plan (rooms, corridors, doors >= 0.8 m, optional clutter boxes).

    Args:
        seed: integer seed; the same seed (and arguments) gives an identical grid.
        size: ``small`` (6.25 m), ``medium`` (16 m, the default), ``large`` (32 m), ``huge`` (128 m), or
            ``(H, W)`` in cells; at 16 px/m the names give 100, 256, 512 and 2048 cells per side.
        clutter: add 1-3 boxes (0.3-0.8 m) to about half the rooms.
        meter2pixel: cells per metre (Table 1: 16).

    Returns:
        An :class:`OccupancyMap` named ``generated-SEED-SIZE`` whose free space is one component the
        0.15 m-radius robot disc can traverse.
    """
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise MapError(f"generated:{seed}: the seed must be a non-negative integer, got {seed!r}")
    size = parse_size(size)
    if not isinstance(meter2pixel, (int, float)):
        raise MapError(f"generated:{seed}: meter2pixel must be a positive number, got {meter2pixel!r}")
    check_meter2pixel(meter2pixel, f"generated:{seed}")
    if isinstance(size, str):
        side = SIZES_M[size] * float(meter2pixel)
        label = size
        check_map_size(side, side, f"generated:{seed}:{label}", f"{1 / meter2pixel:g} m/cell")
        h = w = int(round(side))
    else:
        h, w = size
        label = f"{h}x{w}"
        check_map_size(h, w, f"generated:{seed}:{label}")
    t = max(1, int(round(WALL_M * meter2pixel)))  # = _Plan.t
    rc = int(math.ceil(ROBOT_RADIUS_M * meter2pixel))
    if min(h, w) < 2 * t + 2 * rc + 3:
        raise MapError(
            f"generated:{seed}: size {h}x{w} cells at {1 / meter2pixel:g} m/cell is too small for a "
            f"{ROBOT_RADIUS_M} m robot"
        )
    rng = np.random.default_rng(seed)
    plan = _Plan(h, w, meter2pixel, rng)
    plan.split(t, h - t, t, w - t)
    plan.doors()
    if clutter:
        plan.clutter()
    grid, filled = ensure_traversable(plan.grid, rc)
    name = f"generated-{seed}-{label}"
    meta = {
        "kind": "generated",
        "seed": int(seed),
        "size": label,
        "clutter": bool(clutter),
        "n_rooms": len(plan.leaves),
        "filled_unreachable_cells": filled,
    }
    return OccupancyMap(
        grid=grid,
        resolution_m=1.0 / meter2pixel,
        name=name,
        source=f"generated:{seed}:{label}",
        metadata=meta,
    )
