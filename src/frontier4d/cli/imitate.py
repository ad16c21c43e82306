"""``frontier4d imitate``: teach the dgcnn frontier network the tour teacher's choices (DAgger).

See :mod:`frontier4d.learning.imitate`. The run folder's ``dgcnn.safetensors`` is a ``dgcnn`` checkpoint
(``frontier4d evaluate --policies dgcnn --checkpoint RUN``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from frontier4d.cli import path_arg
from frontier4d.cli.train import (
    check_maps_for_training,
    check_run_folder,
    default_train_maps,
)
from frontier4d.config import check_int
from frontier4d.errors import ConfigError
from frontier4d.maps import resolve_map_specs
from frontier4d.overrides import apply_set, parse_value, split_item


def register(sub: argparse._SubParsersAction) -> None:

    p = sub.add_parser(
        "imitate", help="teach the dgcnn network the tour teacher's frontier choices (DAgger, resumable)"
    )
    p.add_argument(
        "--out", required=True, type=path_arg, help="run folder (config, metrics, dataset, weights)"
    )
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
    p.add_argument(
        "--env",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="an EnvConfig setting of the collection episodes, as evaluate --env takes it, e.g. "
        "--env sensor_randomization=true (recorded in the run's config as ImitateConfig.env)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="processes (or Ray actors) that roll the episodes; default: the run's config (workers); "
        "the episodes do not depend on it, so it may change on --resume",
    )
    p.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help="roll the episodes on Ray actors (frontier4d[ray]): `local` starts Ray on this machine; "
        "`auto`, HOST:PORT or ray://HOST:PORT join a running cluster; allowed with --resume",
    )
    p.set_defaults(func=_run)


def _log(msg: str) -> None:
    print(f"[imitate] {msg}", file=sys.stderr, flush=True)


def _run(args: argparse.Namespace) -> int:
    # lazy: torch loads only when this command runs, not for every `frontier4d` call
    from frontier4d.learning.dagger import ImitateConfig
    from frontier4d.learning.imitate import imitate
    from frontier4d.policies.dgcnn import SHIPPED_WEIGHTS

    out = Path(args.out)
    check_int("--seed", args.seed, 0)
    check_run_folder(out, args.resume)  # a file, or a folder that cannot be made, fails before any work
    if args.resume:
        extend = [s for s in (args.set or []) if s.split("=", 1)[0].strip() == "iterations"]
        if args.maps or args.init_weights or args.env or len(extend) != len(args.set or []):
            raise ConfigError(
                "--resume continues the run as configured; drop --maps, --init-weights, --env and every "
                "--set but --set iterations=N (which extends the run)"
            )
        iterations = None
        if extend:
            iterations = apply_set(ImitateConfig(), extend[-1:]).iterations
        where = {"workers": args.workers, "ray_address": args.ray}
        imitate(out, [], "", resume=True, log=_log, iterations=iterations, **where)
        return 0
    cfg = apply_set(ImitateConfig(), args.set)
    if args.env:
        env = dict(cfg.env)
        for item in args.env:
            names, raw = split_item(item, "--env", "FIELD=VALUE, e.g. sensor_randomization=true")
            env[".".join(names)] = parse_value(raw)
        cfg = dataclasses.replace(cfg, env=env).validate()
    maps = resolve_map_specs(args.maps) if args.maps else default_train_maps()
    check_maps_for_training(maps, bool(args.maps), "imitate")
    init = Path(args.init_weights) if args.init_weights else SHIPPED_WEIGHTS
    imitate(out, maps, init, cfg, seed=args.seed, log=_log, workers=args.workers, ray_address=args.ray)
    print(out / "dgcnn.safetensors")
    return 0
