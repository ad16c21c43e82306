"""HouseExpo maps: the JSON records (rasterised as pseudoSLAM does) and the 100 px/m PNG renders (their
outline polygon recovered and re-rasterised as the JSON would be)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from frontier4d.errors import MapError
from frontier4d.grid import mask_bbox
from frontier4d.maps.contour import drop_collinear, simplify_closed, trace_outer_boundary
from frontier4d.maps.images import as_gray_255, check_file, finish_map, read_image, target_res
from frontier4d.maps.occupancy import OccupancyMap, check_map_size
from frontier4d.maps.raster import rasterize_houseexpo

HOUSEEXPO_PNG_PPM = 100
HOUSEEXPO_PNG_BORDER = 25
HOUSEEXPO_MIN_VERTEX_M = 0.10
"""Geometry of the ``png_100ppm`` renders (their SOURCE.md): pixel (col, row) is the point
((col - 25) / 100 + 0.10, (row - 25) / 100 + 0.10) m."""


# ------------------------------------------------------------------------------------------- HouseExpo


def read_houseexpo_verts(path: Path | str) -> np.ndarray:
    """The ``verts`` polygon (metres, ``float [N, 2]``) of a HouseExpo JSON record."""
    path = Path(path)
    check_file(path)
    try:
        data = json.loads(path.read_text())
    except UnicodeDecodeError:
        raise MapError(f"{path}: invalid JSON (not a text file)") from None
    except json.JSONDecodeError as exc:
        raise MapError(f"{path}: invalid JSON ({exc})") from None
    except RecursionError:
        raise MapError(f"{path}: invalid JSON (nested too deeply)") from None
    if not isinstance(data, dict) or "verts" not in data:
        raise MapError(f"{path}: not a HouseExpo record (no 'verts' key)")
    try:
        verts = np.asarray(data["verts"])
        if verts.dtype.kind in "bUS":  # true/false or strings: not coordinates
            raise TypeError
        verts = verts.astype(np.float64)
    except (TypeError, ValueError, OverflowError):
        raise MapError(f"{path}: 'verts' must be a list of [x, y] pairs of numbers") from None
    if verts.ndim != 2 or verts.shape[1] != 2:
        raise MapError(f"{path}: 'verts' must be a list of [x, y] pairs, got shape {verts.shape}")
    if len(verts) < 3:
        raise MapError(f"{path}: polygon has {len(verts)} vertices, needs at least 3")
    if not np.isfinite(verts).all():
        raise MapError(f"{path}: 'verts' contains non-finite values")
    return verts


def load_houseexpo_json(path: Path | str, *, meter2pixel: float = 16) -> OccupancyMap:
    """HouseExpo JSON -> map, exactly as pseudoSLAM ``jsonReader.read_json`` (``border_pad = 1``)."""
    path = Path(path)
    res = target_res(meter2pixel, str(path))
    verts = read_houseexpo_verts(path)
    w_m, h_m = (float(v) for v in np.ptp(verts, axis=0))
    check_map_size(h_m * meter2pixel + 3, w_m * meter2pixel + 3, str(path), f"{res:g} m/cell")
    free = rasterize_houseexpo(verts, meter2pixel, border_pad=1)
    return finish_map(~free, res, path, path.stem, "houseexpo-json", metadata={"n_vertices": int(len(verts))})


def _cm_to_m(c: np.ndarray) -> np.ndarray:
    """Invert ``int(v * 100)`` for HouseExpo's 0.01 m vertices: pick k with int(k / 100 * 100) == c."""
    c = np.asarray(c, dtype=np.int64)
    k = c.copy()
    k[(k / 100 * 100).astype(np.int64) != c] += 1
    return k / 100


def recover_houseexpo_polygon(
    free: np.ndarray,
    *,
    ppm: float = HOUSEEXPO_PNG_PPM,
    border_pad: int = HOUSEEXPO_PNG_BORDER,
    min_vertex_m: float = HOUSEEXPO_MIN_VERTEX_M,
    simplify_tol_px: float = 0.0,
) -> np.ndarray:
    """Outline polygon (metres, ``float [N, 2]``) of a pseudoSLAM render ``free`` (bool, True = free).

    The outer boundary of the largest free component is traced; collinear runs are dropped and, when
    ``simplify_tol_px > 0``, Douglas-Peucker is applied. Collinear-run simplification alone is the default:
    HouseExpo walls carry 1 cm steps that change the 16 px/m raster, and on the 5 JSON maps it reproduces
    the direct raster in all but 2 of 116,000 cells (Douglas-Peucker at 1 px: 99.7-100%).
    Pixel -> metre: ``x = (col - border_pad) / ppm + min_vertex_m`` (and ``y`` from ``row``), with the
    float truncation of ``int(v * 100)`` undone for the 100 px/m case.
    """
    from scipy import ndimage

    free = np.asarray(free, dtype=bool)
    lab, n = ndimage.label(free, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        raise MapError("no free space to trace")
    if n > 1:
        sizes = np.bincount(lab.ravel())[1:]
        free = lab == (1 + int(np.argmax(sizes)))
    chain = trace_outer_boundary(free)
    pts = simplify_closed(chain, simplify_tol_px) if simplify_tol_px > 0 else drop_collinear(chain)
    rows, cols = pts[:, 0], pts[:, 1]
    if ppm == 100:
        off = int(min_vertex_m * 100)
        return np.stack([_cm_to_m(cols - border_pad + off), _cm_to_m(rows - border_pad + off)], axis=1)
    return np.stack([(cols - border_pad) / ppm + min_vertex_m, (rows - border_pad) / ppm + min_vertex_m], 1)


def load_houseexpo_png(path: Path | str, *, meter2pixel: float = 16) -> OccupancyMap:
    """A ``png_100ppm`` HouseExpo render -> the map its JSON would give at ``meter2pixel``."""
    path = Path(path)
    res = target_res(meter2pixel, str(path))
    gray = as_gray_255(read_image(path))
    free = gray >= 128
    if not free.any():
        raise MapError(f"{path}: the image has no free space")
    verts = recover_houseexpo_polygon(free)
    if len(verts) < 3:
        raise MapError(f"{path}: recovered outline has {len(verts)} vertices, needs at least 3")
    grid_free = rasterize_houseexpo(verts, meter2pixel, border_pad=1)
    return finish_map(
        ~grid_free,
        res,
        path,
        path.stem,
        "houseexpo-png",
        metadata={"n_vertices": int(len(verts)), "verts_m": verts.tolist()},
    )


def looks_like_houseexpo_png(gray: np.ndarray) -> bool:
    vals = np.unique(gray)
    if not np.isin(vals, (0, 255)).all():
        return False
    box = mask_bbox(gray == 255)
    b = HOUSEEXPO_PNG_BORDER
    h, w = gray.shape
    return box == (b, h - b + 1, b, w - b + 1)
