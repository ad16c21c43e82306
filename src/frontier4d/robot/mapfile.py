"""ROS ``map_server`` map files (YAML + PGM/PNG) as tri-state OccupancyGrids, read and written.

:func:`frontier4d.maps.load_map` reads the same files as a simulator's ground truth (free or not, at
1/16 m). A map saved mid-exploration needs all three states instead, at its own resolution:
:func:`read_map_yaml` returns the OccupancyGrid ``map_server`` would publish (``int8``: ``-1`` unknown,
``0`` free, ``100`` occupied; ``mode: scale`` keeps the greys in between as 1..99), row 0 the bottom row
of the image (y up). :func:`write_map_yaml` writes what ``map_saver`` writes (trinary: 254 free, 0
occupied, 205 unknown).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from frontier4d.errors import MapError
from frontier4d.maps.ros import read_map_server_doc


def _number(doc: dict, key: str, default: float, path: Path) -> float:
    v = doc.get(key, default)
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise MapError(f"{path}: {key} must be a number, got {v!r}") from None
    if not math.isfinite(f):
        raise MapError(f"{path}: {key} must be finite, got {v!r}")
    return f


def read_map_yaml(path: str | Path) -> tuple[np.ndarray, float, tuple[float, float, float]]:
    """``(grid int8 [H, W], resolution_m, origin (x, y, yaw))`` of a map_server YAML and its image.

    Occupancy ``p = (255 - v) / 255`` (``v / 255`` with ``negate: 1``; colour channels averaged):
    ``p > occupied_thresh`` is 100, ``p < free_thresh`` is 0, else -1 (``mode: trinary``, the default),
    or ``round(99 * (p - free_thresh) / (occupied_thresh - free_thresh))`` (``mode: scale``);
    ``mode: raw`` reads the pixel as the value (0..100; anything else -1). Every problem is one MapError
    naming the file."""
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    if not path.is_file():
        raise MapError(f"{path}: map file not found" + (" (a folder)" if path.is_dir() else ""))
    doc = read_map_server_doc(path)
    res = _number(doc, "resolution", 0.0, path)
    if not res > 0:
        raise MapError(f"{path}: resolution must be > 0 metres per pixel, got {doc['resolution']!r}")
    origin = doc.get("origin", [0.0, 0.0, 0.0])
    if not isinstance(origin, (list, tuple)) or len(origin) != 3:
        raise MapError(f"{path}: origin must be [x, y, yaw], got {origin!r}")
    try:
        ox, oy, oyaw = (float(v) for v in origin)
    except (TypeError, ValueError):
        raise MapError(f"{path}: origin must be three numbers, got {origin!r}") from None
    if not all(math.isfinite(v) for v in (ox, oy, oyaw)):
        raise MapError(f"{path}: origin must be finite, got {origin!r}")
    negate = doc.get("negate", 0)
    if negate not in (0, 1):
        raise MapError(f"{path}: negate must be 0 or 1, got {negate!r}")
    occ_t = _number(doc, "occupied_thresh", 0.65, path)
    free_t = _number(doc, "free_thresh", 0.196, path)
    if not 0.0 <= free_t < occ_t <= 1.0:
        raise MapError(f"{path}: need 0 <= free_thresh < occupied_thresh <= 1, got {free_t} and {occ_t}")
    mode = str(doc.get("mode", "trinary"))
    if mode not in ("trinary", "scale", "raw"):
        raise MapError(f"{path}: unknown mode {mode!r} (trinary, scale or raw)")
    image = Path(str(doc["image"]))
    if not image.is_absolute():
        image = path.parent / image
    if not image.is_file():
        raise MapError(f"{path}: image {image} not found")
    try:
        with Image.open(image) as im:
            v = np.asarray(im.convert("RGB") if im.mode not in ("L", "I;16", "I") else im).astype(np.float64)
    except (UnidentifiedImageError, OSError, ValueError, Image.DecompressionBombError) as exc:
        raise MapError(f"{path}: unreadable image {image} ({exc})") from None
    if v.ndim == 3:
        v = v.mean(axis=2)
    if v.ndim != 2 or v.size == 0:
        raise MapError(f"{path}: image {image} is empty")
    v = np.flipud(v)  # image row 0 is the map's top row; OccupancyGrid row 0 is its bottom row
    grid = np.full(v.shape, -1, dtype=np.int8)
    if mode == "raw":
        ok = (v >= 0) & (v <= 100)
        grid[ok] = v[ok].astype(np.int8)
    else:
        p = v / 255.0 if negate else (255.0 - v) / 255.0
        if mode == "scale":
            mid = (p >= free_t) & (p <= occ_t)
            grid[mid] = np.round(99.0 * (p[mid] - free_t) / (occ_t - free_t)).astype(np.int8)
        grid[p > occ_t] = 100
        grid[p < free_t] = 0
    return grid, res, (ox, oy, oyaw)


def write_map_yaml(
    path: str | Path,
    grid: np.ndarray,
    resolution_m: float,
    origin: tuple[float, float, float],
    *,
    free_thresh: int = 25,
    occupied_thresh: int = 65,
) -> Path:
    """Write ``grid`` (OccupancyGrid values) as ``map_saver`` does: ``PATH`` (YAML) and ``PATH`` with
    ``.pgm`` (trinary: ``<= free_thresh`` 254, ``>= occupied_thresh`` 0, the rest 205). Returns the YAML."""
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    g = np.asarray(grid)
    img = np.full(g.shape, 205, dtype=np.uint8)
    img[(g >= 0) & (g <= free_thresh)] = 254
    img[g >= occupied_thresh] = 0
    pgm = path.with_suffix(".pgm")
    Image.fromarray(np.flipud(img)).save(pgm)
    ox, oy, oyaw = (float(v) for v in origin)
    path.write_text(
        f"image: {pgm.name}\nresolution: {float(resolution_m):.6f}\n"
        f"origin: [{ox:.6f}, {oy:.6f}, {oyaw:.6f}]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    return path
