"""Seeded SLAM-like noise on any map: the defects of maps that gmapping or slam_toolbox write.

Clean floor plans (HouseExpo, :mod:`frontier4d.maps.generator`) have straight walls and empty rooms.
Real robot maps do not: walls are ragged by a cell or two, furniture and clutter stand in the rooms,
isolated speckle cells dot the free space, some wall cells are missing and walls have gaps the laser
sees through but the robot cannot pass. :func:`slamlike` adds all five to a ground-truth grid,
deterministically from a seed (the same map, seed and :class:`SlamNoiseConfig` give the same grid, bit
for bit), so the failures real maps cause can be reproduced on any map and learned policies can train on
such maps.

What is added, in this order (all sizes in metres, converted at the map's resolution; every random draw
comes from one ``np.random.default_rng(seed)``):

1. **Furniture clutter**: ``clutter_per_m2 * free area`` boxes and discs of ``clutter_size_m``, centred
   in free space at least ``clearance_m`` plus their half size from the nearest obstacle, so they never
   close a passage of the robot's width.
2. **Ragged walls**: a smooth random field (Gaussian noise blurred over ``ragged_corr_m``) decides, along
   every obstacle boundary, which free cells within ``ragged_depth_m`` of it become obstacle (bumps)
   and which boundary obstacle cells with obstacle behind them become free (dents: a dent never opens a
   wall, its inner cell stays).
3. **Missing wall cells**: a fraction ``missing_wall_frac`` of the boundary obstacle cells become free
   (one-cell holes; a hole through a one-cell wall lets the laser through).
4. **Open gaps**: ``gaps_per_m2 * free area`` gaps of ``gap_width_m`` carved across walls at random
   boundary cells (wide enough for a beam, too narrow for the robot's disc when ``gap_width_m`` is
   below its diameter).
5. **Speckle**: every free cell becomes obstacle with probability ``speckle_prob`` (single cells).

Finally (``keep_connected``) every cell of the robot's configuration space that the noise cut off from
the original map's largest C-space component is reconnected by undoing the noise in the cut-off cells'
neighbourhood, so the map stays explorable: the largest C-space component of the result holds at least
``min_cspace_fraction`` of the original's cells (checked; MapError otherwise).

Map spec: ``slamlike:SPEC`` (noise seed 0) or ``slamlike:SEED:SPEC``, e.g. ``slamlike:3:generated:3``;
``SPEC`` is any spec :func:`frontier4d.maps.load_map` takes.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from frontier4d.errors import MapError
from frontier4d.maps.occupancy import ROBOT_RADIUS_M, OccupancyMap

SPEC_PREFIX = "slamlike:"


@dataclass(frozen=True)
class SlamNoiseConfig:
    """How much of each defect :func:`slamlike` adds (defaults: a cluttered lab map of a 2D SLAM)."""

    clutter_per_m2: float = 0.15
    """Furniture pieces per square metre of free space."""
    clutter_size_m: tuple[float, float] = (0.2, 0.7)
    """Side (boxes) or diameter (discs) of a piece of furniture, drawn uniformly in this range."""
    clearance_m: float = 0.45
    """Free distance kept between a piece of furniture and any obstacle (a passage for the robot)."""
    ragged_depth_m: float = 0.12
    """How far wall bumps reach into free space (about two cells at 16 px/m)."""
    ragged_corr_m: float = 0.15
    """Correlation length of the raggedness along a wall."""
    ragged_frac: float = 0.35
    """Fraction of the wall-adjacent cells the raggedness changes (bumps and dents together)."""
    missing_wall_frac: float = 0.01
    """Fraction of the boundary obstacle cells that go missing (one-cell holes)."""
    gaps_per_m2: float = 0.01
    """Open gaps in walls per square metre of free space."""
    gap_width_m: float = 0.2
    """Width of an open gap (below the robot's 0.3 m diameter: the laser passes, the robot does not)."""
    speckle_prob: float = 0.003
    """Probability that a free cell becomes an isolated obstacle cell."""
    robot_radius_m: float = ROBOT_RADIUS_M
    """The robot whose configuration space is kept connected."""
    keep_connected: bool = True
    """Undo the noise where it cut the original largest C-space component apart."""
    min_cspace_fraction: float = 0.8
    """The largest C-space component must keep at least this fraction of the original's cells."""

    def validate(self) -> SlamNoiseConfig:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "keep_connected":
                if not isinstance(v, bool):
                    raise MapError(f"SlamNoiseConfig.keep_connected must be a bool, got {v!r}")
                continue
            vals = v if isinstance(v, tuple) else (v,)
            if not all(isinstance(x, (int, float)) and math.isfinite(x) and x >= 0 for x in vals):
                raise MapError(f"SlamNoiseConfig.{f.name} must be finite numbers >= 0, got {v!r}")
        lo, hi = self.clutter_size_m
        if lo > hi:
            raise MapError(f"SlamNoiseConfig.clutter_size_m must be (low, high), got {self.clutter_size_m}")
        for n in ("ragged_frac", "missing_wall_frac", "speckle_prob", "min_cspace_fraction"):
            if getattr(self, n) > 1:
                raise MapError(f"SlamNoiseConfig.{n} must be at most 1, got {getattr(self, n)}")
        return self


def _disk(r: float) -> np.ndarray:
    k = int(math.floor(r))
    y, x = np.ogrid[-k : k + 1, -k : k + 1]
    return x * x + y * y <= r * r + 1e-9


def _cspace_labels(obst: np.ndarray, radius_cells: float) -> tuple[np.ndarray, np.ndarray]:
    free = ~ndimage.binary_dilation(obst, structure=_disk(radius_cells)) if radius_cells >= 1 else ~obst
    lab, n = ndimage.label(free, structure=np.ones((3, 3), dtype=bool))
    sizes = np.bincount(lab.reshape(-1), minlength=n + 1)
    sizes[0] = 0
    return lab, sizes


def _boundary(obst: np.ndarray) -> np.ndarray:
    """Obstacle cells with a free 4-neighbour."""
    free = ~obst
    near = np.zeros_like(obst)
    near[1:] |= free[:-1]
    near[:-1] |= free[1:]
    near[:, 1:] |= free[:, :-1]
    near[:, :-1] |= free[:, 1:]
    return obst & near


def _add_clutter(obst: np.ndarray, cfg: SlamNoiseConfig, res: float, rng: np.random.Generator) -> None:
    free = ~obst
    n = int(rng.poisson(cfg.clutter_per_m2 * free.sum() * res * res))
    if n == 0:
        return
    clearance = ndimage.distance_transform_edt(free)
    h, w = obst.shape
    lo, hi = cfg.clutter_size_m
    for _ in range(n):
        size = rng.uniform(lo, hi) / res
        half = 0.5 * size
        ok = clearance >= half + cfg.clearance_m / res
        cand = np.flatnonzero(ok)
        if cand.size == 0:
            return
        r, c = divmod(int(cand[rng.integers(cand.size)]), w)
        k = int(math.ceil(half))
        r0, r1, c0, c1 = max(r - k, 0), min(r + k + 1, h), max(c - k, 0), min(c + k + 1, w)
        yy, xx = np.mgrid[r0:r1, c0:c1]
        if rng.random() < 0.5:  # a box, axis-aligned like most furniture in a map
            piece = (np.abs(yy - r) <= half) & (np.abs(xx - c) <= half * rng.uniform(0.5, 1.0))
        else:
            piece = (yy - r) ** 2 + (xx - c) ** 2 <= half * half
        obst[r0:r1, c0:c1] |= piece
        clearance[r0:r1, c0:c1][piece] = 0.0  # later pieces keep their distance roughly (not recomputed)


def _ragged(obst: np.ndarray, cfg: SlamNoiseConfig, res: float, rng: np.random.Generator) -> None:
    field = ndimage.gaussian_filter(rng.standard_normal(obst.shape), sigma=max(cfg.ragged_corr_m / res, 0.5))
    field /= field.std() or 1.0
    q = float(np.clip(cfg.ragged_frac / 2.0, 0.0, 0.5))
    hi_t = np.quantile(field, 1.0 - q) if q > 0 else np.inf
    lo_t = np.quantile(field, q) if q > 0 else -np.inf
    depth = max(cfg.ragged_depth_m / res, 1.0)
    dist_free = ndimage.distance_transform_edt(~obst)  # free cells: distance to the nearest obstacle
    bumps = (~obst) & (dist_free <= depth) & (field >= hi_t)
    # dents: boundary obstacle cells whose removal keeps an obstacle cell behind them (no hole)
    inner = ndimage.binary_erosion(obst, structure=np.ones((3, 3), dtype=bool), border_value=1)
    behind = ndimage.binary_dilation(inner) & obst
    dents = _boundary(obst) & behind & ~inner & (field <= lo_t)
    obst |= bumps
    obst &= ~dents


def _holes(obst: np.ndarray, cfg: SlamNoiseConfig, res: float, rng: np.random.Generator) -> None:
    h, w = obst.shape
    edge = np.zeros_like(obst)
    edge[[0, -1], :] = True
    edge[:, [0, -1]] = True
    bnd = np.flatnonzero(_boundary(obst) & ~edge)
    if bnd.size == 0:
        return
    miss = bnd[rng.random(bnd.size) < cfg.missing_wall_frac]
    obst.reshape(-1)[miss] = False
    n_gaps = int(rng.poisson(cfg.gaps_per_m2 * (~obst).sum() * res * res))
    half = 0.5 * cfg.gap_width_m / res
    depth = int(math.ceil(0.3 / res))  # through walls up to 0.3 m thick
    for _ in range(n_gaps):
        r, c = divmod(int(bnd[rng.integers(bnd.size)]), w)
        # the wall's normal: towards the free side
        win = ~obst[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2]
        fr, fc = np.nonzero(win)
        if fr.size == 0:
            continue
        nr = float(np.mean(fr) - (r - max(r - 1, 0)))
        nc = float(np.mean(fc) - (c - max(c - 1, 0)))
        norm = math.hypot(nr, nc)
        if norm < 1e-9:
            continue
        nr, nc = nr / norm, nc / norm
        k = int(math.ceil(half)) + depth + 1
        r0, r1, c0, c1 = max(r - k, 1), min(r + k + 1, h - 1), max(c - k, 1), min(c + k + 1, w - 1)
        yy, xx = np.mgrid[r0:r1, c0:c1]
        along = (yy - r) * nr + (xx - c) * nc  # along the normal (into free space > 0)
        across = np.abs(-(yy - r) * nc + (xx - c) * nr)
        cut = (across <= half) & (along <= 0.5) & (along >= -depth)
        obst[r0:r1, c0:c1] &= ~cut


def _reconnect(obst: np.ndarray, orig: np.ndarray, cfg: SlamNoiseConfig, res: float) -> None:
    """Undo the noise near the original main C-space component's cells the noise cut off."""
    rad = cfg.robot_radius_m / res
    lab0, sizes0 = _cspace_labels(orig, rad)
    if sizes0.max(initial=0) == 0:
        return
    main0 = lab0 == int(np.argmax(sizes0))
    grow = _disk(2.0 * rad + 3.0)
    for _ in range(6):
        lab, sizes = _cspace_labels(obst, rad)
        main = lab == int(np.argmax(sizes)) if sizes.max(initial=0) else np.zeros_like(obst)
        # C-space cells of the original main component that are still free but cut off from the main one
        lost = main0 & (lab > 0) & ~main
        if not lost.any():
            return
        # restore the original around them: whatever closes their passage lies within a robot diameter
        region = ndimage.binary_dilation(lost, structure=grow)
        obst[region] = orig[region]


def slamlike(occ_map: OccupancyMap, seed: int = 0, config: SlamNoiseConfig | None = None) -> OccupancyMap:
    """``occ_map`` with SLAM-like defects (module docstring), seeded by ``seed``.

    Returns a new :class:`OccupancyMap` (``name`` gets a ``-slamlike<seed>`` suffix, ``metadata`` the
    noise settings); the border ring of the grid is left as it was."""
    cfg = (config if config is not None else SlamNoiseConfig()).validate()
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise MapError(f"slamlike noise seed must be an integer >= 0, got {seed!r}")
    res = float(occ_map.resolution_m)
    orig = np.asarray(occ_map.grid) != 0
    obst = orig.copy()
    rng = np.random.default_rng(int(seed))
    _add_clutter(obst, cfg, res, rng)
    _ragged(obst, cfg, res, rng)
    _holes(obst, cfg, res, rng)
    speck = (~obst) & (rng.random(obst.shape) < cfg.speckle_prob)
    obst |= speck
    obst[[0, -1], :] = orig[[0, -1], :]
    obst[:, [0, -1]] = orig[:, [0, -1]]
    if cfg.keep_connected:
        _reconnect(obst, orig, cfg, res)
        rad = cfg.robot_radius_m / res
        _, s0 = _cspace_labels(orig, rad)
        _, s1 = _cspace_labels(obst, rad)
        if s0.max(initial=0) and s1.max(initial=0) < cfg.min_cspace_fraction * s0.max():
            raise MapError(
                f"{occ_map.name}: slamlike noise (seed {seed}) left {s1.max(initial=0)} of the "
                f"{s0.max()} cells of the robot's largest C-space component; lower the noise"
            )
    meta = {**occ_map.metadata, "slamlike": {"seed": int(seed), **dataclasses.asdict(cfg)}}
    return dataclasses.replace(
        occ_map,
        grid=obst.astype(np.uint8),
        name=f"{occ_map.name}-slamlike{int(seed)}",
        source=f"{SPEC_PREFIX}{int(seed)}:{occ_map.source or occ_map.name}",
        metadata=meta,
    )


_SEED = re.compile(r"^(\d+):(.*)$")


def parse_slamlike_spec(spec: str) -> tuple[int, str] | None:
    """``(seed, inner spec)`` of ``slamlike:[SEED:]SPEC``; None for any other spec; MapError when empty."""
    if not spec.startswith(SPEC_PREFIX):
        return None
    rest = spec[len(SPEC_PREFIX) :]
    m = _SEED.match(rest)
    seed, inner = (int(m.group(1)), m.group(2)) if m else (0, rest)
    if not inner.strip():
        raise MapError(f"{spec}: expected slamlike:[SEED:]SPEC, e.g. slamlike:3:generated:3")
    return seed, inner
