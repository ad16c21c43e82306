"""Map loaders: every supported format -> :class:`OccupancyMap` at the simulator resolution.

Supported kinds (``kind=`` / ``--kind``):

``houseexpo-json``  HouseExpo JSON record (``verts`` in metres), rasterised exactly as pseudoSLAM's
                    ``jsonReader.read_json`` (paper Sec. V-A): ``border_pad = 1``, filled polygon = free.
``houseexpo-png``   a pseudoSLAM render at 100 px/m with ``border_pad = 25`` (``png_100ppm``); the outline
                    polygon is recovered and re-rasterised as the JSON would be.
``dungeon``         DungeonMaps / ARiADNE / DARE PNGs (127 obstacle, 195 free, 208 start marker; RGBA files
                    are converted like ``skimage.io.imread(as_gray=True) * 255``); free = grey > 150.
                    Default 0.05 m/px (not stated by the datasets; it makes a 640x480 map 32 x 24 m and its
                    narrowest corridors about 1 m wide).
``image``           a plain occupancy image: free = grey >= 230 (white), everything else obstacle.
                    Default 0.05 m/px (the usual ROS ``map_server`` resolution).
``ros``             ROS ``map_server`` YAML + PGM/PNG (trinary / scale / raw). Unknown cells -> obstacle.
``kth``             KTH MapEx floors (``occ_map.png`` + ``valid_space.png``, 0.1 m/px): free = occ 254 and
                    valid_space > 0.
``npy``             ``uint8`` array, 1 = obstacle, 0 = free; default 1/16 m per cell.

All grids are resampled to ``1 / meter2pixel`` metres per cell (see :func:`resample_obstacles`).
"""

from __future__ import annotations

import json
import math
import os
import re
import warnings
from pathlib import Path

import numpy as np

from frontier4d.config import is_positive_number
from frontier4d.errors import Frontier4DWarning, MapError
from frontier4d.grid import mask_bbox
from frontier4d.maps.contour import drop_collinear, simplify_closed, trace_outer_boundary
from frontier4d.maps.occupancy import OccupancyMap, check_map_size, check_meter2pixel, shown_number
from frontier4d.maps.raster import rasterize_houseexpo

KINDS: tuple[str, ...] = ("houseexpo-json", "houseexpo-png", "dungeon", "image", "ros", "kth", "npy")
DEFAULT_RESOLUTION_M: dict[str, float] = {
    "dungeon": 0.05,
    "image": 0.05,
    "kth": 0.1,
    "npy": 1.0 / 16,
    "houseexpo-png": 0.01,
}
"""Source metres per pixel assumed for each family when the file does not state it."""

HOUSEEXPO_PNG_PPM = 100
HOUSEEXPO_PNG_BORDER = 25
HOUSEEXPO_MIN_VERTEX_M = 0.10
"""Geometry of the ``png_100ppm`` renders (their SOURCE.md): pixel (col, row) is the point
((col - 25) / 100 + 0.10, (row - 25) / 100 + 0.10) m."""

IMAGE_FREE_THRESHOLD = 230
DUNGEON_FREE_THRESHOLD = 150
DUNGEON_START_GREY = 208
_IMAGE_EXT = {".png", ".pgm", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm"}
_HEX_ID = re.compile(r"^[0-9a-f]{32}$")


# --------------------------------------------------------------------------------------------- helpers


def _check_resolution(res: float | None, where: str) -> None:
    if res is None:
        return
    if not is_positive_number(res):
        raise MapError(
            f"{where}: resolution must be a positive number of metres per pixel, got {shown_number(res)}"
        )


def _read_image(path: Path) -> np.ndarray:
    """Read an image as an array (L, LA, RGB, RGBA, I;16 ...) with Pillow; MapError when unreadable."""
    from PIL import Image, UnidentifiedImageError

    _check_file(path)
    try:
        with Image.open(path) as im:
            im.load()
            if im.mode in ("P", "PA", "CMYK", "YCbCr", "1"):
                im = im.convert("RGBA" if "A" in im.mode or "transparency" in im.info else "L")
            a = np.asarray(im)
    except Image.DecompressionBombError as exc:
        raise MapError(f"{path}: image too large ({exc})") from None
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as exc:
        raise MapError(f"{path}: unreadable image ({exc})") from None
    if a.ndim not in (2, 3) or a.size == 0:
        raise MapError(f"{path}: unreadable image (array shape {a.shape})")
    return a


def as_gray_255(a: np.ndarray) -> np.ndarray:
    """Grey levels 0..255 (float) as ``skimage.io.imread(path, as_gray=True) * 255`` computes them.

    RGBA is first blended on white (``skimage.color.rgba2rgb``), then
    ``grey = 0.2125 R + 0.7154 G + 0.0721 B`` (``skimage.color.rgb2gray``).
    """
    a = np.asarray(a)
    if a.ndim == 2:
        return a.astype(np.float64) * (255.0 / np.iinfo(a.dtype).max if a.dtype.kind == "u" else 1.0)
    f = a.astype(np.float64) / (np.iinfo(a.dtype).max if a.dtype.kind == "u" else 1.0)
    if f.shape[2] == 2:  # LA
        g, alpha = f[..., 0], f[..., 1]
        return ((1.0 - alpha) + alpha * g) * 255.0
    rgb = f[..., :3]
    if f.shape[2] == 4:
        alpha = f[..., 3:4]
        rgb = (1.0 - alpha) + alpha * rgb
    return (0.2125 * rgb[..., 0] + 0.7154 * rgb[..., 1] + 0.0721 * rgb[..., 2]) * 255.0


def resample_obstacles(obstacle: np.ndarray, src_res_m: float, dst_res_m: float) -> np.ndarray:
    """Resample a boolean obstacle grid from ``src_res_m`` to ``dst_res_m`` metres per cell.

    The output has ``round(H * src / dst) x round(W * src / dst)`` cells covering the same extent.
    Up-sampling (``dst <= src``) takes the source pixel under each target cell centre (no wall can vanish:
    every source pixel contains a target centre). Down-sampling marks a target cell obstacle when any source
    pixel it overlaps is an obstacle, so thin walls survive and stay 8-connected.
    """
    obstacle = np.asarray(obstacle, dtype=bool)
    if math.isclose(src_res_m, dst_res_m, rel_tol=1e-9):
        return obstacle.copy()
    h, w = obstacle.shape
    scale = src_res_m / dst_res_m
    oh, ow = max(1, int(round(h * scale))), max(1, int(round(w * scale)))
    if dst_res_m <= src_res_m:
        rows = np.minimum(((np.arange(oh) + 0.5) / scale).astype(np.int64), h - 1)
        cols = np.minimum(((np.arange(ow) + 0.5) / scale).astype(np.int64), w - 1)
        return obstacle[np.ix_(rows, cols)]
    eps = 1e-9

    def spans(n_out: int, n_in: int) -> tuple[np.ndarray, np.ndarray]:
        lo = np.floor(np.arange(n_out) / scale + eps).astype(np.int64)
        hi = np.ceil((np.arange(n_out) + 1) / scale - eps).astype(np.int64)
        return np.clip(lo, 0, n_in - 1), np.clip(hi, 1, n_in)

    r0, r1 = spans(oh, h)
    c0, c1 = spans(ow, w)
    # any-obstacle pooling via a 2-D prefix sum
    s = np.zeros((h + 1, w + 1), dtype=np.int64)
    s[1:, 1:] = np.cumsum(np.cumsum(obstacle, axis=0), axis=1)
    tot = s[r1][:, c1] - s[r0][:, c1] - s[r1][:, c0] + s[r0][:, c0]
    return tot > 0


def _finish(
    obstacle: np.ndarray,
    res_m: float,
    path: Path | str,
    name: str,
    kind: str,
    src_res_m: float | None = None,
    **kw,
) -> OccupancyMap:
    obstacle = np.asarray(obstacle, dtype=bool)
    if obstacle.size == 0 or obstacle.all():
        raise MapError(f"{path}: the map has no free space")
    meta = {"kind": kind, "source_shape": tuple(int(s) for s in obstacle.shape)}
    if src_res_m is not None:
        meta["source_resolution_m"] = float(src_res_m)
        scale = float(src_res_m) / res_m
        h, w = obstacle.shape[0] * scale, obstacle.shape[1] * scale
        at = f"{float(src_res_m):g} m/pixel resampled to {res_m:g} m/cell"
        if math.isfinite(h) and math.isfinite(w):
            h, w = round(h), round(w)
        check_map_size(h, w, str(path), at)
        if h < 1 or w < 1:
            ph, pw = obstacle.shape
            raise MapError(
                f"{path}: at {float(src_res_m):g} m/pixel the {ph}x{pw}-pixel map is "
                f"{ph * src_res_m:g} x {pw * src_res_m:g} m, less than one {res_m:g} m cell across "
                "(check its resolution, --resolution-m / resolution_m)"
            )
        obstacle = resample_obstacles(obstacle, src_res_m, res_m)
        if obstacle.all():
            raise MapError(f"{path}: the map has no free space after resampling to {res_m:g} m/cell")
    meta.update(kw.pop("metadata", {}))
    return OccupancyMap(
        grid=obstacle.astype(np.uint8), resolution_m=res_m, name=name, source=str(path), metadata=meta, **kw
    )


def _target_res(meter2pixel: float, where: str) -> float:
    return 1.0 / check_meter2pixel(meter2pixel, where)


# ------------------------------------------------------------------------------------------- HouseExpo


def read_houseexpo_verts(path: Path | str) -> np.ndarray:
    """The ``verts`` polygon (metres, ``float [N, 2]``) of a HouseExpo JSON record."""
    path = Path(path)
    _check_file(path)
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
    res = _target_res(meter2pixel, str(path))
    verts = read_houseexpo_verts(path)
    w_m, h_m = (float(v) for v in np.ptp(verts, axis=0))
    check_map_size(h_m * meter2pixel + 3, w_m * meter2pixel + 3, str(path), f"{res:g} m/cell")
    free = rasterize_houseexpo(verts, meter2pixel, border_pad=1)
    return _finish(~free, res, path, path.stem, "houseexpo-json", metadata={"n_vertices": int(len(verts))})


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
    res = _target_res(meter2pixel, str(path))
    gray = as_gray_255(_read_image(path))
    free = gray >= 128
    if not free.any():
        raise MapError(f"{path}: the image has no free space")
    verts = recover_houseexpo_polygon(free)
    if len(verts) < 3:
        raise MapError(f"{path}: recovered outline has {len(verts)} vertices, needs at least 3")
    grid_free = rasterize_houseexpo(verts, meter2pixel, border_pad=1)
    return _finish(
        ~grid_free,
        res,
        path,
        path.stem,
        "houseexpo-png",
        metadata={"n_vertices": int(len(verts)), "verts_m": verts.tolist()},
    )


def _looks_like_houseexpo_png(gray: np.ndarray) -> bool:
    vals = np.unique(gray)
    if not np.isin(vals, (0, 255)).all():
        return False
    box = mask_bbox(gray == 255)
    b = HOUSEEXPO_PNG_BORDER
    h, w = gray.shape
    return box == (b, h - b + 1, b, w - b + 1)


# ---------------------------------------------------------------------------------- images and arrays


def load_dungeon(
    path: Path | str, *, meter2pixel: float = 16, resolution_m: float | None = None
) -> OccupancyMap:
    """DungeonMaps / ARiADNE / DARE PNG: free = grey > 150 (incl. the 208 start block), else obstacle.

    The start marker (grey 208) becomes ``start_cell``: the cell under its centroid, at the target resolution.
    """
    path = Path(path)
    src = DEFAULT_RESOLUTION_M["dungeon"] if resolution_m is None else resolution_m
    _check_resolution(src, str(path))
    res = _target_res(meter2pixel, str(path))
    gray = np.floor(as_gray_255(_read_image(path)) + 1e-6)
    free = gray > DUNGEON_FREE_THRESHOLD
    start = None
    marker = np.argwhere(gray == DUNGEON_START_GREY)
    if marker.size:
        r, c = (marker.mean(axis=0) + 0.5) * src
        start = (int(r / res), int(c / res))
    m = _finish(~free, res, path, path.stem, "dungeon", src_res_m=src)
    if start is not None and 0 <= start[0] < m.shape[0] and 0 <= start[1] < m.shape[1]:
        m.start_cell = start
    return m


def load_image(
    path: Path | str,
    *,
    meter2pixel: float = 16,
    resolution_m: float | None = None,
    free_threshold: float = IMAGE_FREE_THRESHOLD,
) -> OccupancyMap:
    """Plain occupancy image: free = grey >= ``free_threshold`` (white), obstacle otherwise."""
    path = Path(path)
    src = DEFAULT_RESOLUTION_M["image"] if resolution_m is None else resolution_m
    _check_resolution(src, str(path))
    res = _target_res(meter2pixel, str(path))
    free = as_gray_255(_read_image(path)) >= free_threshold
    return _finish(~free, res, path, path.stem, "image", src_res_m=src)


def load_npy(path: Path | str, *, meter2pixel: float = 16, resolution_m: float | None = None) -> OccupancyMap:
    """``.npy`` ground truth (``uint8``/bool, 1 = obstacle, 0 = free) at ``resolution_m`` (default 1/16 m)."""
    path = Path(path)
    src = DEFAULT_RESOLUTION_M["npy"] if resolution_m is None else resolution_m
    _check_resolution(src, str(path))
    res = _target_res(meter2pixel, str(path))
    _check_file(path)
    with open(path, "rb") as fh:
        if fh.read(6) != b"\x93NUMPY":
            raise MapError(f"{path}: not a .npy file (no NumPy header)")
    try:
        a = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise MapError(f"{path}: unreadable .npy file ({exc})") from None
    if a.size == 0:
        raise MapError(f"{path}: the map is empty (array shape {a.shape})")
    if a.ndim != 2:
        raise MapError(f"{path}: expected a 2-D array, got shape {a.shape}")
    if a.dtype.kind not in "biu" or not np.isin(np.unique(a), (0, 1)).all():
        raise MapError(
            f"{path}: expected values 1 = obstacle, 0 = free (got dtype {a.dtype}, "
            f"values {np.unique(a)[:5].tolist()})"
        )
    return _finish(a != 0, res, path, path.stem, "npy", src_res_m=src)


def load_kth(path: Path | str, *, meter2pixel: float = 16, resolution_m: float | None = None) -> OccupancyMap:
    """KTH MapEx floor (a folder, or its ``occ_map.png``): free = occ == 254 and valid_space > 0."""
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    src = DEFAULT_RESOLUTION_M["kth"] if resolution_m is None else resolution_m
    _check_resolution(src, str(path))
    res = _target_res(meter2pixel, str(path))
    occ_p, valid_p = folder / "occ_map.png", folder / "valid_space.png"
    for p in (occ_p, valid_p):
        if not p.is_file():
            raise MapError(f"{p}: file not found (a KTH map folder needs occ_map.png and valid_space.png)")
    occ, valid = _read_image(occ_p), _read_image(valid_p)
    if occ.ndim != 2 or valid.ndim != 2 or occ.shape != valid.shape:
        raise MapError(
            f"{folder}: occ_map.png {occ.shape} and valid_space.png {valid.shape} must be "
            f"single-channel images of the same size"
        )
    free = (occ == 254) & (valid > 0)
    return _finish(~free, res, folder, folder.name, "kth", src_res_m=src)


def load_ros(path: Path | str, *, meter2pixel: float = 16, resolution_m: float | None = None) -> OccupancyMap:
    """ROS ``map_server`` YAML + image, resampled to ``1 / meter2pixel`` m per cell.

    Occupancy ``p = (255 - v) / 255`` (``v / 255`` when ``negate: 1``; channels averaged). Mode
    ``trinary`` (default) and ``scale``: free iff ``p < free_thresh``; ``raw``: ``v`` is the occupancy
    0..100 (255 unknown), free iff ``v == 0``; greys 101..254 are unknown, as map_server reads them
    (with a warning: they suggest a trinary image). ``negate`` must be 0 or 1. The ground truth only
    needs ``free_thresh`` (every cell not free is an obstacle); ``occupied_thresh`` is range-checked.
    Occupied and unknown cells are both obstacle in the ground truth (the simulator must never drive into
    space nobody mapped). The image is flipped vertically so that grid row 0 is the ROS map's bottom row:
    then cell ``(r, c)`` covers world ``origin + (c * res, r * res)`` and ``origin_m`` is the YAML origin
    (its yaw is kept in ``metadata``). ``resolution_m`` overrides the YAML's resolution.
    """
    import yaml

    path = Path(path)
    res = _target_res(meter2pixel, str(path))
    _check_file(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except UnicodeDecodeError:
        raise MapError(f"{path}: invalid YAML (not a text file)") from None
    except yaml.YAMLError as exc:
        raise MapError(f"{path}: invalid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise MapError(f"{path}: not a map_server YAML (expected a mapping)")
    for key in ("image", "resolution"):
        if key not in doc:
            raise MapError(f"{path}: missing required key {key!r}")
    src = doc["resolution"] if resolution_m is None else resolution_m
    if isinstance(src, str):  # 1.0e6 or 5e-2 (no exponent sign, no dot) are strings to YAML 1.1, not to ROS
        try:
            src = float(src)
        except ValueError:
            pass
    _check_resolution(src, str(path))
    if not isinstance(doc["image"], str) or not doc["image"].strip():
        raise MapError(f"{path}: 'image' must be an image file name, got {doc['image']!r}")
    img_path = Path(doc["image"])
    if not img_path.is_absolute():
        img_path = path.parent / img_path
    if not img_path.is_file():
        raise MapError(f"{path}: image {img_path} not found" + (" (a folder)" if img_path.is_dir() else ""))
    try:
        negate = int(doc.get("negate", 0))
        occ_t = float(doc.get("occupied_thresh", 0.65))
        free_t = float(doc.get("free_thresh", 0.196))
        origin = [float(v) for v in doc.get("origin", [0.0, 0.0, 0.0])]
    except (TypeError, ValueError, OverflowError):
        raise MapError(f"{path}: negate/occupied_thresh/free_thresh/origin must be numbers") from None
    if len(origin) < 2:
        raise MapError(f"{path}: origin must be [x, y, yaw]")
    if not all(math.isfinite(v) for v in origin):
        raise MapError(f"{path}: origin must be finite, got {origin}")
    neg_v = doc.get("negate", 0)
    if not (neg_v in (0, 1) or (isinstance(neg_v, str) and neg_v.strip() in ("0", "1"))):
        raise MapError(f"{path}: negate must be 0 or 1, got {neg_v!r}")
    for key, t in (("occupied_thresh", occ_t), ("free_thresh", free_t)):
        if not 0.0 <= t <= 1.0:
            raise MapError(f"{path}: {key} must be a number in [0, 1], got {t!r}")
    mode = str(doc.get("mode", "trinary"))
    if mode not in ("trinary", "scale", "raw"):
        raise MapError(f"{path}: unknown mode {mode!r} (trinary, scale or raw)")
    a = _read_image(img_path)
    v = a.astype(np.float64)
    if v.ndim == 3:
        v = v[..., : 3 if v.shape[2] >= 3 else 1].mean(axis=2)
    if mode == "raw":
        # map_server raw mode: the pixel value is the occupancy, 0 (free) .. 100 (occupied), 255 unknown;
        # map_saver never writes 101..254, which are the free / unknown greys of a trinary or scale image
        stray = v[(v > 100) & (v < 255)]
        if stray.size:
            lo, hi = float(stray.min()), float(stray.max())
            values = f"value {lo:g}" if lo == hi else f"values {lo:g}-{hi:g}"
            warnings.warn(  # map_server reads them as unknown, and so does this loader (not free)
                f"{path}: mode 'raw' reads each pixel as an occupancy 0-100 (0 = free, 255 = unknown), but "
                f"{img_path.name} has {stray.size} pixels of {values}, read as unknown (greys of a "
                "trinary/scale image? then use mode: trinary)",
                Frontier4DWarning,
                stacklevel=2,
            )
        free = v == 0
    else:
        p = v / 255.0 if negate else (255.0 - v) / 255.0
        free = p < free_t
    free = np.flipud(free)
    # map_server's maps are mostly map.yaml, one folder per building: name them after their folder
    name = path.parent.name if path.stem in ("map", "map_server") and path.parent.name else path.stem
    return _finish(
        ~free,
        res,
        path,
        name,
        "ros",
        src_res_m=float(src),
        origin_m=(origin[0], origin[1]),
        metadata={
            "image": str(img_path),
            "mode": mode,
            "occupied_thresh": occ_t,
            "free_thresh": free_t,
            "negate": negate,
            "origin_yaw_rad": origin[2] if len(origin) > 2 else 0.0,
            "rows_flipped": True,
        },
    )


# ------------------------------------------------------------------------------ spec resolution / data


def data_dir() -> Path | None:
    """Where shared map data lives: ``$FRONTIER4D_DATA``, else ``../shared/data`` next to the repo or the
    current directory, else None. A ``$FRONTIER4D_DATA`` that is not a folder is a MapError (a typo must
    not quietly fall back to other maps)."""
    env = os.environ.get("FRONTIER4D_DATA")
    if env:
        if not Path(env).is_dir():
            raise MapError(f"FRONTIER4D_DATA={env}: not a folder (set it to the map data folder or unset it)")
        return Path(env)
    repo = Path(__file__).resolve().parents[3]
    for c in (repo.parent / "shared" / "data", Path.cwd().parent / "shared" / "data"):
        if c.is_dir():
            return c
    return None


def _houseexpo_by_id(map_id: str) -> Path:
    d = data_dir()
    if d is None:
        raise MapError(f"{map_id}: HouseExpo id given but no data folder found (set FRONTIER4D_DATA)")
    for p in (d / "houseexpo" / "json" / f"{map_id}.json", d / "houseexpo" / "png_100ppm" / f"{map_id}.png"):
        if p.is_file():
            return p
    raise MapError(f"{map_id}: HouseExpo id not found in {d / 'houseexpo'}/{{json,png_100ppm}}")


def _is_kth_folder(p: Path) -> bool:
    return p.is_dir() and (p / "occ_map.png").is_file() and (p / "valid_space.png").is_file()


def _name_the_kind(path: Path) -> str:
    return f"name its kind in the spec, e.g. image:{path} (kinds: {', '.join(KINDS)}), or pass --kind / kind="


def _map_list_hint(path: Path) -> str:
    """For a ``.txt`` given as one map: what a map list is, where it is taken, and its first entry."""
    first = None
    try:
        with open(path, encoding="utf-8") as fh:
            for line in fh:
                line = line.split("#", 1)[0].strip()
                if line:
                    first = line
                    break
    except (OSError, UnicodeDecodeError):
        pass
    hint = (
        "a .txt file is read as a map list (one HouseExpo id, map path or generated:SEED per line) only "
        "where several maps are taken, e.g. `frontier4d evaluate --maps`; here give one map"
    )
    if first is not None and (_HEX_ID.match(first) or _GEN.match(first)):
        hint += f", e.g. its first entry {first}"
    return hint


def infer_kind(path: Path) -> str:
    """The map kind of a file from its extension, folder layout and content; MapError if undecidable."""
    ext = path.suffix.lower()
    kth_file = path.name in ("occ_map.png", "valid_space.png") and _is_kth_folder(path.parent)
    if _is_kth_folder(path) or kth_file:
        return "kth"
    if path.is_dir():
        raise MapError(
            f"{path}: a folder, not a map file (name one map in it; `frontier4d evaluate --maps` and "
            "resolve_map_specs take a folder of maps)"
        )
    if ext == ".json":
        return "houseexpo-json"
    if ext in (".yaml", ".yml"):
        return "ros"
    if ext == ".npy":
        return "npy"
    if ext in _IMAGE_EXT:
        if ext == ".png" and path.parent.name == "png_100ppm":
            return "houseexpo-png"
        gray = np.floor(as_gray_255(_read_image(path)) + 1e-6).astype(np.int64)
        if _looks_like_houseexpo_png(gray):
            return "houseexpo-png"
        vals = set(np.unique(gray).tolist())
        if {127} <= vals and vals & {194, 195} and vals <= {127, 194, 195, DUNGEON_START_GREY}:
            return "dungeon"
        raise MapError(f"{path}: cannot tell what kind of map this image is; {_name_the_kind(path)}")
    if ext == ".txt":
        raise MapError(f"{path}: unknown map file type '.txt'; {_map_list_hint(path)}")
    raise MapError(f"{path}: unknown map file type {ext or '(no extension)'!r}; {_name_the_kind(path)}")


def _check_file(path: Path) -> None:
    """MapError unless ``path`` is a file: not found, or a folder where a map file was expected."""
    if path.is_dir():
        raise MapError(f"{path}: a folder, not a map file")
    if not path.is_file():
        raise MapError(f"{path}: file not found")


def _spec_str(spec) -> str:
    """A map spec as a string; MapError for anything but a non-empty string or path."""
    try:
        s = os.fsdecode(spec)
    except TypeError:
        raise MapError(f"a map spec must be a path or string, got {type(spec).__name__} {spec!r}") from None
    if not s.strip():
        raise MapError("empty map spec: expected a map file, a folder, a HouseExpo id or generated:SEED")
    return s


_GEN = re.compile(r"^generated:(-?\d+)(?::([A-Za-z]+|\d+x\d+))?$")


def split_kind(spec: str) -> tuple[str | None, str]:
    """``("image", "plan.png")`` for the spec ``image:plan.png`` (any of :data:`KINDS` as a prefix: the
    way to name a map's kind wherever only a spec can be given, e.g. ``frontier4d evaluate --maps``);
    ``(None, spec)`` for every other spec, and for a file whose own name has that form."""
    head, sep, rest = spec.partition(":")
    if sep and head in KINDS and rest and not Path(spec).exists():
        return head, rest
    return None, spec


def load_map(
    spec: str | os.PathLike,
    *,
    kind: str | None = None,
    meter2pixel: float = 16,
    seed: int | None = None,
    resolution_m: float | None = None,
) -> OccupancyMap:
    """Load any supported map as an :class:`OccupancyMap` at ``1 / meter2pixel`` m per cell.

    Args:
        spec: a file path (or KTH folder), ``generated:SEED`` / ``generated:SEED:SIZE`` (SIZE =
            small | medium | large | huge | HxW), ``generated`` (uses ``seed``), or a bare 32-hex-digit
            HouseExpo id looked up in ``data_dir()/houseexpo/{json,png_100ppm}``; ``KIND:PATH`` (e.g.
            ``image:plan.png``) names the kind of the file; ``slamlike:[SEED:]SPEC`` is the map of
            ``SPEC`` with seeded SLAM-like noise (:mod:`frontier4d.maps.slamlike`).
        kind: one of :data:`KINDS` (or ``generated``); inferred when None. A ``generated`` spec takes
            no other kind.
        meter2pixel: simulator resolution, cells per metre (Table 1: 16; at least
            :data:`~frontier4d.maps.occupancy.MIN_METER2PIXEL`, one cell per metre).
        seed: seed for ``generated`` specs without one (a different seed than the spec's is a MapError).
        resolution_m: source metres per pixel for image / array kinds (overrides the family default or the
            ROS YAML); ignored by HouseExpo and generated maps (they carry metric geometry).
    """
    from frontier4d.maps.generator import generate_floorplan, parse_size

    s = _spec_str(spec)
    _check_resolution(resolution_m, s)
    from frontier4d.maps.slamlike import parse_slamlike_spec, slamlike

    noisy = parse_slamlike_spec(s)
    if noisy is not None:  # slamlike:[SEED:]SPEC: the map of SPEC with SLAM-like noise
        inner = load_map(noisy[1], kind=kind, meter2pixel=meter2pixel, seed=seed, resolution_m=resolution_m)
        return slamlike(inner, noisy[0])
    if kind is not None and kind not in (*KINDS, "generated"):
        raise MapError(f"{s}: unknown map kind {kind!r} (one of {', '.join(KINDS)}, generated)")
    prefixed, s = split_kind(s)
    if prefixed is not None:
        if kind is not None and kind != prefixed:
            raise MapError(
                f"{prefixed}:{s}: the spec names kind {prefixed!r} but --kind / kind= gives {kind!r}"
            )
        kind = prefixed
    m = _GEN.match(s)
    is_gen = bool(m) or s == "generated"
    if is_gen and kind not in (None, "generated"):
        given = f"{prefixed}:{s}: the spec names" if prefixed else f"{s}: --kind / kind= gives"
        raise MapError(f"{given} kind {kind!r}, but a generated: map takes no kind (drop it)")
    if kind == "generated" and not is_gen:
        raise MapError(
            f"{s}: --kind / kind= 'generated' needs a generated map spec (generated:SEED[:SIZE], or "
            "generated with --seed / seed=)"
        )
    if is_gen:
        if m:
            gseed, size = int(m.group(1)), m.group(2) or "medium"
            if seed is not None and seed != gseed:
                raise MapError(
                    f"{s}: the spec names seed {gseed} but --seed / seed= gives {seed} (give the seed once: "
                    f"generated:{seed}{':' + m.group(2) if m.group(2) else ''}, or generated with --seed)"
                )
        else:
            if seed is None:
                raise MapError(f"{s}: a generated map needs a seed (generated:SEED, or --seed / seed=)")
            gseed, size = seed, "medium"
        return generate_floorplan(gseed, size=parse_size(size, s), meter2pixel=meter2pixel)
    if s.startswith("generated:") and not Path(s).exists():
        raise MapError(
            f"{s}: not a generated-map spec; expected generated:SEED[:SIZE] with an integer SEED and "
            "SIZE = small, medium, large, huge or HxW"
        )
    if _HEX_ID.match(s) and not Path(s).exists():
        path = _houseexpo_by_id(s)
    else:
        path = Path(s)
    if not path.exists():
        raise MapError(f"{path}: file not found")
    if kind is None:
        kind = infer_kind(path)
    if kind == "houseexpo-json":
        return load_houseexpo_json(path, meter2pixel=meter2pixel)
    if kind == "houseexpo-png":
        return load_houseexpo_png(path, meter2pixel=meter2pixel)
    loader = {
        "dungeon": load_dungeon,
        "image": load_image,
        "ros": load_ros,
        "kth": load_kth,
        "npy": load_npy,
    }[kind]
    return loader(path, meter2pixel=meter2pixel, resolution_m=resolution_m)


_MAP_EXT = {".json", ".yaml", ".yml", ".npy"} | _IMAGE_EXT


def resolve_map_specs(specs: list[str]) -> list[str]:
    """Expand map specs into single-map specs.

    A folder gives every map file in it, sorted (a KTH map folder stays one map; a folder of KTH map
    folders gives each); a ``.txt`` file gives one HouseExpo id or path per line (``#`` comments, blank
    lines skipped; relative paths are relative to the list file); ``KIND:PATH`` gives ``KIND:`` before
    each map of ``PATH``; ``generated:...`` and everything else pass through unchanged.
    """
    out: list[str] = []
    for spec in specs:
        s = _spec_str(spec)
        kind, rest = split_kind(s)
        if kind is not None:  # KIND:PATH: every map the path gives, of that kind
            out.extend(f"{kind}:{q}" for q in resolve_map_specs([rest]))
            continue
        p = Path(s)
        if s.startswith(("generated", "slamlike:")):
            out.append(s)
        elif p.is_dir():
            if _is_kth_folder(p):
                out.append(str(p))
                continue
            items = []
            for q in sorted(p.iterdir()):
                if _is_kth_folder(q):
                    items.append(str(q))
                elif q.is_file() and q.suffix.lower() in _MAP_EXT and not q.stem.endswith("_visualization"):
                    items.append(str(q))
            if not items:
                raise MapError(f"{p}: folder holds no map files")
            out.extend(items)
        elif p.suffix.lower() == ".txt":
            if not p.is_file():
                raise MapError(f"{p}: file not found")
            try:
                text = p.read_text()
            except (UnicodeDecodeError, OSError) as exc:
                raise MapError(f"{p}: unreadable map list ({exc})") from None
            n_before = len(out)
            for n, line in enumerate(text.splitlines(), 1):
                line = line.split("#", 1)[0].strip()
                if not line:
                    continue
                if _HEX_ID.match(line) or line.startswith("generated"):
                    out.append(line)
                else:
                    kind, rest = split_kind(line)
                    q = Path(rest)
                    q = q if q.is_absolute() else p.parent / q
                    if not q.exists():
                        raise MapError(f"{q}: file not found (listed in {p}, line {n})")
                    out.append(f"{kind}:{q}" if kind else str(q))
            if len(out) == n_before:
                raise MapError(f"{p}: map list holds no maps")
        else:
            out.append(s)
    return out
