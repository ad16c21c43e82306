"""ROS ``map_server`` maps (YAML + PGM/PNG; trinary / scale / raw) and KTH MapEx floors."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from frontier4d.errors import Frontier4DWarning, MapError
from frontier4d.maps.images import (
    DEFAULT_RESOLUTION_M,
    check_file,
    check_resolution,
    finish_map,
    read_image,
    target_res,
)
from frontier4d.maps.occupancy import OccupancyMap


def load_kth(path: Path | str, *, meter2pixel: float = 16, resolution_m: float | None = None) -> OccupancyMap:
    """KTH MapEx floor (a folder, or its ``occ_map.png``): free = occ == 254 and valid_space > 0."""
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    src = DEFAULT_RESOLUTION_M["kth"] if resolution_m is None else resolution_m
    check_resolution(src, str(path))
    res = target_res(meter2pixel, str(path))
    occ_p, valid_p = folder / "occ_map.png", folder / "valid_space.png"
    for p in (occ_p, valid_p):
        if not p.is_file():
            raise MapError(f"{p}: file not found (a KTH map folder needs occ_map.png and valid_space.png)")
    occ, valid = read_image(occ_p), read_image(valid_p)
    if occ.ndim != 2 or valid.ndim != 2 or occ.shape != valid.shape:
        raise MapError(
            f"{folder}: occ_map.png {occ.shape} and valid_space.png {valid.shape} must be "
            f"single-channel images of the same size"
        )
    free = (occ == 254) & (valid > 0)
    return finish_map(~free, res, folder, folder.name, "kth", src_res_m=src)


def read_map_server_doc(path: Path) -> dict:
    """The parsed ``map_server`` YAML document at ``path``: a mapping holding ``image`` and
    ``resolution``, else one MapError naming the file."""
    import yaml

    try:
        doc = yaml.safe_load(path.read_text())
    except UnicodeDecodeError:
        raise MapError(f"{path}: invalid YAML (not a text file)") from None
    except yaml.YAMLError as exc:
        raise MapError(f"{path}: invalid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise MapError(f"{path}: not a map_server YAML (expected a mapping with image and resolution)")
    for key in ("image", "resolution"):
        if key not in doc:
            raise MapError(f"{path}: missing required key {key!r}")
    return doc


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
    path = Path(path)
    res = target_res(meter2pixel, str(path))
    check_file(path)
    doc = read_map_server_doc(path)
    src = doc["resolution"] if resolution_m is None else resolution_m
    if isinstance(src, str):  # 1.0e6 or 5e-2 (no exponent sign, no dot) are strings to YAML 1.1, not to ROS
        try:
            src = float(src)
        except ValueError:
            pass
    check_resolution(src, str(path))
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
    a = read_image(img_path)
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
    return finish_map(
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
