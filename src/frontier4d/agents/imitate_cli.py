"""``frontier4d imitate``: teach the dgcnn frontier network the tour teacher's choices (DAgger).

See :mod:`frontier4d.agents.imitate`. The run folder's ``dgcnn.safetensors`` is a ``dgcnn`` checkpoint
(``frontier4d evaluate --policies dgcnn --checkpoint RUN``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from frontier4d.errors import ConfigError, MapError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "imitate", help="teach the dgcnn network the tour teacher's frontier choices (DAgger, resumable)"
    )
    p.add_argument("--out", required=True, help="run folder (config, metrics, dataset, weights)")
    p.add_argument(
        "--maps",
        nargs="+",
        default=None,
        help="map specs (files, folders, id lists, generated:SEED); default: HouseExpo train maps",
    )
    p.add_argument(
        "--init-weights",
        default=None,
        metavar="PATH",
        help="dgcnn weights to start from (default: the shipped dgcnn weights)",
    )
    p.add_argument("--resume", action="store_true", help="continue the run in --out after its last iteration")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override an ImitateConfig field, e.g. --set iterations=8 (JSON values)",
    )
    p.set_defaults(func=_run)


def _config(items: list[str]):
    from frontier4d.agents.imitate import ImitateConfig

    cfg = ImitateConfig()
    fields = {f.name for f in dataclasses.fields(cfg)}
    kw = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set expects FIELD=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        if k not in fields:
            known = ", ".join(sorted(fields))
            raise ConfigError(f"--set: unknown ImitateConfig field {k!r} (fields: {known})")
        try:
            kw[k] = json.loads(v)
        except ValueError:
            kw[k] = v
    return dataclasses.replace(cfg, **kw).validate()


def _log(msg: str) -> None:
    print(f"[imitate] {msg}", file=sys.stderr, flush=True)


def _run(args: argparse.Namespace) -> int:
    from frontier4d.agents.dgcnn import SHIPPED_WEIGHTS
    from frontier4d.agents.imitate import imitate
    from frontier4d.agents.train_cli import (
        check_not_test_split,
        check_train_maps,
        default_train_maps,
        describe_train_maps,
    )
    from frontier4d.maps import resolve_map_specs

    out = Path(args.out)
    if args.resume:
        if args.maps or args.set or args.init_weights:
            raise ConfigError(
                "--resume continues the run as configured; drop --maps, --set and --init-weights"
            )
        imitate(out, [], "", resume=True, log=_log)
        return 0
    cfg = _config(args.set)
    maps = resolve_map_specs(args.maps) if args.maps else default_train_maps()
    if not maps:
        raise MapError("no training maps")
    print(f"[imitate] {describe_train_maps(maps, explicit=bool(args.maps))}", file=sys.stderr, flush=True)
    check_not_test_split(maps)
    check_train_maps(maps)
    init = Path(args.init_weights) if args.init_weights else SHIPPED_WEIGHTS
    imitate(out, maps, init, cfg, seed=args.seed, log=_log)
    print(out / "dgcnn.safetensors")
    return 0
