"""Image and array maps (``dungeon``, ``image``, ``npy``) and the helpers every loader shares: reading an
image as grey levels, resampling obstacles to the simulator resolution, the final :class:`OccupancyMap`."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from frontier4d.config import is_positive_number
from frontier4d.errors import MapError
from frontier4d.maps.occupancy import OccupancyMap, check_map_size, check_meter2pixel, shown_number

DEFAULT_RESOLUTION_M: dict[str, float] = {
    "dungeon": 0.05,
    "image": 0.05,
    "kth": 0.1,
    "npy": 1.0 / 16,
    "houseexpo-png": 0.01,
}
"""Source metres per pixel assumed for each family when the file does not state it."""

IMAGE_FREE_THRESHOLD = 230
DUNGEON_FREE_THRESHOLD = 150
DUNGEON_START_GREY = 208
IMAGE_EXT = {".png", ".pgm", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm"}


# --------------------------------------------------------------------------------------------- helpers


def check_resolution(res: float | None, where: str) -> None:
    if res is None:
        return
    if not is_positive_number(res):
        raise MapError(
            f"{where}: resolution must be a positive number of metres per pixel, got {shown_number(res)}"
        )


def read_image(path: Path) -> np.ndarray:
    """Read an image as an array (L, LA, RGB, RGBA, I;16 ...) with Pillow; MapError when unreadable."""
    from PIL import Image, UnidentifiedImageError

    check_file(path)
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


def finish_map(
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


def target_res(meter2pixel: float, where: str) -> float:
    return 1.0 / check_meter2pixel(meter2pixel, where)


# ---------------------------------------------------------------------------------- images and arrays


def load_dungeon(
    path: Path | str, *, meter2pixel: float = 16, resolution_m: float | None = None
) -> OccupancyMap:
    """DungeonMaps / ARiADNE / DARE PNG: free = grey > 150 (incl. the 208 start block), else obstacle.

    The start marker (grey 208) becomes ``start_cell``: the cell under its centroid, at the target resolution.
    """
    path = Path(path)
    src = DEFAULT_RESOLUTION_M["dungeon"] if resolution_m is None else resolution_m
    check_resolution(src, str(path))
    res = target_res(meter2pixel, str(path))
    gray = np.floor(as_gray_255(read_image(path)) + 1e-6)
    free = gray > DUNGEON_FREE_THRESHOLD
    start = None
    marker = np.argwhere(gray == DUNGEON_START_GREY)
    if marker.size:
        r, c = (marker.mean(axis=0) + 0.5) * src
        start = (int(r / res), int(c / res))
    m = finish_map(~free, res, path, path.stem, "dungeon", src_res_m=src)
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
    check_resolution(src, str(path))
    res = target_res(meter2pixel, str(path))
    free = as_gray_255(read_image(path)) >= free_threshold
    return finish_map(~free, res, path, path.stem, "image", src_res_m=src)


def load_npy(path: Path | str, *, meter2pixel: float = 16, resolution_m: float | None = None) -> OccupancyMap:
    """``.npy`` ground truth (``uint8``/bool, 1 = obstacle, 0 = free) at ``resolution_m`` (default 1/16 m)."""
    path = Path(path)
    src = DEFAULT_RESOLUTION_M["npy"] if resolution_m is None else resolution_m
    check_resolution(src, str(path))
    res = target_res(meter2pixel, str(path))
    check_file(path)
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
    return finish_map(a != 0, res, path, path.stem, "npy", src_res_m=src)


def check_file(path: Path) -> None:
    """MapError unless ``path`` is a file: not found, or a folder where a map file was expected."""
    if path.is_dir():
        raise MapError(f"{path}: a folder, not a map file")
    if not path.is_file():
        raise MapError(f"{path}: file not found")
