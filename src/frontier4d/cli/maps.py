"""``frontier4d maps export|show|info INPUT``: load a map and write, draw or describe its ground truth."""

from __future__ import annotations

import argparse
import math
import warnings
from pathlib import Path

import numpy as np

from frontier4d.config import EnvConfig
from frontier4d.errors import Frontier4DWarning, MapError
from frontier4d.maps.images import DEFAULT_RESOLUTION_M
from frontier4d.maps.specs import KINDS, load_map, resolve_map_specs
from frontier4d.overrides import override
from frontier4d.sim import Simulator
from frontier4d.viz.maps import plot_map


def _add_map_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "input", help="map file (or KTH map folder), HouseExpo id, or generated:SEED[:SIZE] (one map)"
    )
    p.add_argument(
        "--kind",
        choices=[*KINDS, "generated"],
        default=None,
        help="map format (inferred from extension and content when omitted)",
    )
    p.add_argument("--seed", type=int, default=None, help="seed for a bare 'generated' input")
    p.add_argument("--meter2pixel", type=float, default=16, help="simulator cells per metre (default 16)")
    p.add_argument(
        "--resolution-m",
        type=float,
        default=None,
        help="source metres per pixel for image/array maps (overrides the family default)",
    )


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("maps", help="load, export, draw or describe maps")
    msub = p.add_subparsers(dest="maps_command", metavar="ACTION", required=True, parser_class=type(p))
    e = msub.add_parser("export", help="write the ground-truth grid as .npy (uint8, 1 = obstacle, 0 = free)")
    _add_map_args(e)
    e.add_argument("--out", required=True, help="output .npy file")
    e.set_defaults(func=_export)
    s = msub.add_parser("show", help="draw the map to an image file")
    _add_map_args(s)
    s.add_argument("--out", required=True, help="output image (.png, .pdf, ...)")
    s.set_defaults(func=_show)
    i = msub.add_parser("info", help="print size, resolution and free area")
    _add_map_args(i)
    i.set_defaults(func=_info)
    x = msub.add_parser(
        "explorable",
        help="count the free cells each explored-ratio definition counts (reachable, observable)",
        description="For each map: the free cells the explored ratio counts under the paper's definition "
        "(reachable: the free component of a start in the largest C-space component) and under the "
        "observable one (those the laser sees from some pose the robot's disc reaches), as a table.",
    )
    x.add_argument("inputs", nargs="+", metavar="MAP", help="map specs (as `frontier4d evaluate --maps`)")
    x.add_argument("--meter2pixel", type=int, default=16, help="simulator cells per metre (default 16)")
    x.add_argument(
        "--env",
        action="append",
        default=[],
        metavar="sim.FIELD=VALUE",
        help="a simulator setting (laser, robot), e.g. --env sim.laser_range_m=8; repeatable",
    )
    x.set_defaults(func=_explorable)


def _load(args: argparse.Namespace):
    return load_map(
        args.input,
        kind=args.kind,
        meter2pixel=args.meter2pixel,
        seed=args.seed,
        resolution_m=args.resolution_m,
    )


def _write_error(out: Path, exc: OSError) -> MapError:
    """One line naming the output and the path the OS refused (``exc.filename`` may be a parent)."""
    where = f": {exc.filename}" if exc.filename and str(exc.filename) != str(out) else ""
    return MapError(f"{out}: cannot write ({exc.strerror or exc}{where})")


def _export(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if out.suffix != ".npy" or out.is_dir():
        raise MapError(f"{out}: --out must be a file name ending in .npy")
    m = _load(args)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        np.save(out, m.grid.astype(np.uint8))
    except OSError as exc:
        raise _write_error(out, exc) from None
    print(f"{m.name}: {m.shape[0]}x{m.shape[1]} cells at {m.resolution_m:.4g} m/cell -> {out}")
    default = DEFAULT_RESOLUTION_M["npy"]
    if not math.isclose(m.resolution_m, default, rel_tol=1e-9):
        warnings.warn(
            f"{out}: a .npy file stores no resolution and loads as {default:g} m/cell; this one is "
            f"{m.resolution_m!r} m/cell, so load it with --resolution-m {m.resolution_m!r}",
            Frontier4DWarning,
            stacklevel=2,
        )
    return 0


def _show(args: argparse.Namespace) -> int:

    out = Path(args.out)
    if out.is_dir():
        raise MapError(f"{out}: is a folder; --out needs an image file name (.png, .pdf, ...)")
    if not out.suffix:  # matplotlib would add .png itself; say the name it really writes
        out = out.with_name(out.name + ".png")
    m = _load(args)
    try:
        out = plot_map(m, out)
    except OSError as exc:
        raise _write_error(out, exc) from None
    except ValueError as exc:  # matplotlib: unsupported format
        raise MapError(f"{out}: cannot write the figure ({exc})") from None
    print(f"{m.name}: drawn to {out}")
    return 0


def _info(args: argparse.Namespace) -> int:
    m = _load(args)
    h, w = m.shape
    print(f"name: {m.name}")
    print(f"kind: {m.metadata.get('kind', '?')}")
    print(f"source: {m.source}")
    print(f"size: {h}x{w} cells ({h * m.resolution_m:.2f} x {w * m.resolution_m:.2f} m, HxW)")
    print(f"resolution: {m.resolution_m:.6g} m/cell ({1 / m.resolution_m:.4g} cells/m)")
    print(
        f"free area: {m.free_area_m2:.2f} m^2 ({int((m.grid == 0).sum())} cells, "
        f"{(m.grid == 0).mean() * 100:.1f}%)"
    )
    if m.start_cell is not None:
        print(f"start cell: {m.start_cell}")
    return 0


def explorable_counts(spec: str, sim_config) -> dict[str, float | int | str]:
    """Free cells of ``spec`` under each explored-ratio definition (``SimConfig.explorable``), for a
    start in the map's largest C-space component (where random starts are drawn)."""
    import dataclasses

    m = load_map(spec, meter2pixel=sim_config.meter2pixel)
    cfg = dataclasses.replace(sim_config, explorable="observable", start_rotation_scan=False)
    sim = Simulator(m, cfg, np.random.default_rng(0))
    sim.reset()
    reach, obs = int(sim.reachable_free.sum()), int(sim.explorable.sum())
    near_sim = Simulator(m, dataclasses.replace(cfg, explorable="nearby"), np.random.default_rng(0))
    near_sim.reset()  # the same start (the same rng draws)
    near = int(near_sim.explorable.sum())
    cell_m2 = sim.resolution_m**2
    return {
        "map": m.name if m.name != "map" else Path(m.source).parent.name or m.name,
        "free": int((m.grid == 0).sum()),
        "reachable": reach,
        "observable": obs,
        "observable_frac": obs / reach if reach else 0.0,
        "reachable_m2": reach * cell_m2,
        "observable_m2": obs * cell_m2,
        "nearby": near,
        "nearby_frac": near / reach if reach else 0.0,
        "nearby_m2": near * cell_m2,
    }


def _explorable(args: argparse.Namespace) -> int:

    bad = [e for e in args.env if not e.startswith("sim.")]
    if bad:
        raise MapError(f"--env {bad[0]!r}: maps explorable takes simulator settings only (sim.FIELD=VALUE)")
    sim = override(EnvConfig(), [f"sim.meter2pixel={args.meter2pixel}", *args.env]).sim
    print(
        f"laser {sim.laser_range_m:g} m / {sim.laser_fov_deg:g} deg, robot radius {sim.robot_radius_m:g} m, "
        f"{sim.meter2pixel:g} cells/m"
    )
    print("| map | free cells | reachable (paper) | observable | nearby | observable, nearby / reachable |")
    print("|---|---:|---:|---:|---:|---:|")
    for spec in resolve_map_specs(args.inputs):
        c = explorable_counts(spec, sim)
        print(
            f"| {c['map']} | {c['free']} | {c['reachable']} ({c['reachable_m2']:.1f} m^2) | "
            f"{c['observable']} ({c['observable_m2']:.1f} m^2) | {c['nearby']} ({c['nearby_m2']:.1f} m^2) | "
            f"{c['observable_frac']:.3f}, {c['nearby_frac']:.3f} |"
        )
    return 0
