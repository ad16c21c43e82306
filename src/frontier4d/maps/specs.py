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

import os
import re
from pathlib import Path

import numpy as np

from frontier4d.errors import MapError
from frontier4d.maps.generator import generate_floorplan, parse_size
from frontier4d.maps.houseexpo import load_houseexpo_json, load_houseexpo_png, looks_like_houseexpo_png
from frontier4d.maps.images import (
    DUNGEON_START_GREY,
    IMAGE_EXT,
    as_gray_255,
    check_resolution,
    load_dungeon,
    load_image,
    load_npy,
    read_image,
)
from frontier4d.maps.occupancy import OccupancyMap
from frontier4d.maps.ros import load_kth, load_ros
from frontier4d.maps.slamlike import parse_slamlike_spec, slamlike

KINDS: tuple[str, ...] = ("houseexpo-json", "houseexpo-png", "dungeon", "image", "ros", "kth", "npy")
_HEX_ID = re.compile(r"^[0-9a-f]{32}$")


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
    if ext in IMAGE_EXT:
        if ext == ".png" and path.parent.name == "png_100ppm":
            return "houseexpo-png"
        gray = np.floor(as_gray_255(read_image(path)) + 1e-6).astype(np.int64)
        if looks_like_houseexpo_png(gray):
            return "houseexpo-png"
        vals = set(np.unique(gray).tolist())
        if {127} <= vals and vals & {194, 195} and vals <= {127, 194, 195, DUNGEON_START_GREY}:
            return "dungeon"
        raise MapError(f"{path}: cannot tell what kind of map this image is; {_name_the_kind(path)}")
    if ext == ".txt":
        raise MapError(f"{path}: unknown map file type '.txt'; {_map_list_hint(path)}")
    raise MapError(f"{path}: unknown map file type {ext or '(no extension)'!r}; {_name_the_kind(path)}")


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

    s = _spec_str(spec)
    check_resolution(resolution_m, s)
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


_MAP_EXT = {".json", ".yaml", ".yml", ".npy"} | IMAGE_EXT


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
