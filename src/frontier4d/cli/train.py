"""``frontier4d train``: double-DQN training of the DGCNN frontier policy on HouseExpo train maps.

``--algo`` picks the learner: ``dgcnn`` (default, this module), ``weight`` (the weight method,
:mod:`frontier4d.learning.weight_learner`) or ``cnn`` (the HouseExpo local-observation baseline,
:mod:`frontier4d.learning.cnn_learner`); each of those modules provides ``training_setup(setup, maps)``.

Default maps: the HouseExpo *train-split* maps in ``data_dir()/houseexpo`` (the 63 train PNGs and 3 train
JSONs of ``index.csv``), else the generated floor plans ``generated:0`` .. ``generated:15``. Maps of the
official HouseExpo test split are refused. ``--config paper`` is the faithful setup (paper net, 32
batch-1 updates per step, random warm-up); ``--config default`` the fast one (narrow net, one spatial
graph, 0.25 m voxels, batched updates, half-teacher warm-up). ``--pretrain-demos N --pretrain-updates M``
adds the DQfD imitation warm start of :mod:`frontier4d.learning.dqn` (greedy teacher, large-margin loss).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import re
import sys
from pathlib import Path

import numpy as np

from frontier4d.cli import path_arg
from frontier4d.config import EnvConfig, SimConfig, check_int
from frontier4d.errors import ConfigError, MapError
from frontier4d.maps import data_dir, load_map, resolve_map_specs
from frontier4d.overrides import apply_set, set_value
from frontier4d.runs import CONFIG_JSON, RunFolder
from frontier4d.sim import Simulator

_HEX = re.compile(r"[0-9a-f]{32}")


def run_configs(name: str):
    """(NetConfig, DQNConfig) of a named training setup (a key of ``frontier4d.nets.NET_CONFIGS``)."""
    # lazy: torch loads only when this command runs, not for every `frontier4d` call
    from frontier4d.learning.dqn import DQNConfig
    from frontier4d.nets import get_net_config

    net = get_net_config(name)
    if name == "paper":
        return net, DQNConfig(paper_updates=True, prefill_teacher_prob=0.0)
    return net, DQNConfig()


def _houseexpo_index(data: Path) -> list[dict]:
    idx = data / "houseexpo" / "index.csv"
    if not idx.is_file():
        return []
    with open(idx, newline="") as fh:
        return list(csv.DictReader(fh))


def default_train_maps() -> list[str]:
    """HouseExpo train-split PNG + JSON maps when the data folder exists, else 16 generated maps."""

    d = data_dir()
    rows = _houseexpo_index(d) if d is not None else []
    maps = [
        str(d / "houseexpo" / r["file"])
        for r in rows
        if r.get("in_map_id_train") == "1" and r.get("format") in ("png_100ppm", "json")
    ]
    return maps if maps else [f"generated:{i}" for i in range(16)]


def describe_train_maps(maps: list[str], explicit: bool) -> str:
    """One line naming what a run trains on; says so when the data folder was not found and the default
    fell back to generated floor plans (an easy mistake when training from a copy of the repository)."""
    n_gen = sum(str(m).startswith("generated") for m in maps)
    if not explicit and n_gen == len(maps):
        return (
            f"training on {len(maps)} generated floor plans: no map data folder was found "
            "(set FRONTIER4D_DATA to train on the HouseExpo train split)"
        )
    what = "the HouseExpo train split" if not explicit else "the --maps given"
    return f"training on {len(maps)} maps ({what}; {n_gen} generated)"


def test_split_ids() -> set[str]:
    """HouseExpo ids of the official test split (``splits/map_id_test.txt`` and ``index.csv``)."""

    d = data_dir()
    if d is None:
        return set()
    ids = {r["id"] for r in _houseexpo_index(d) if r.get("in_map_id_test") == "1"}
    split = d / "houseexpo" / "splits" / "map_id_test.txt"
    if split.is_file():
        ids |= {line.strip() for line in split.read_text().splitlines() if line.strip()}
    return ids


def check_not_test_split(specs: list[str]) -> None:
    """MapError naming every spec that is a HouseExpo test-split map (the split is only read when a spec
    names a HouseExpo id: generated maps need no data folder)."""
    ids = {}
    for s in specs:
        stem = Path(s).stem if not s.startswith("generated") else ""
        hexes = set(_HEX.findall(stem.lower())) | ({s.lower()} if _HEX.fullmatch(s.lower()) else set())
        if hexes:
            ids[s] = hexes
    test = test_split_ids() if ids else set()
    bad = [s for s, hexes in ids.items() if hexes & test]
    if bad:
        raise MapError(
            f"refusing to train on HouseExpo test-split map(s): {', '.join(bad[:5])}"
            + (f" and {len(bad) - 5} more" if len(bad) > 5 else "")
        )


def make_env_factory(maps: list[str]):
    """A factory for :class:`frontier4d.env.ExploreEnv` on ``maps`` (paper Table 1 environment)."""

    try:  # lazy: a broken environment install is one ConfigError of this command, not of every command
        from frontier4d.env import ExploreEnv
    except ImportError as exc:
        raise ConfigError(f"the exploration environment cannot be imported ({exc})") from exc

    def factory():
        return ExploreEnv(maps=maps, config=EnvConfig())

    return factory


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train the DGCNN frontier policy (or --algo weight|cnn) with double DQN")
    p.add_argument(
        "--out", required=True, type=path_arg, help="run folder (config, metrics, checkpoints, weights)"
    )
    p.add_argument(
        "--algo",
        default="dgcnn",
        choices=["dgcnn", "weight", "cnn"],
        help="what to train: the DGCNN frontier policy, the weight method or the cnn baseline",
    )
    p.add_argument(
        "--config",
        default=None,
        choices=["default", "group", "tour", "tour-committed", "tour-pieces", "paper"],
        help="training setup (group: the default net plus the group-size channel; tour: plus the tour "
        "channel of whole frontier groups (dtour's), the architecture of the shipped weights; "
        "tour-committed: the same net reading the committed tour's channel (ctour's); tour-pieces: "
        "reading the channel over pieces of the groups (stour's, the shipped weights'); default: default)",
    )
    p.add_argument(
        "--maps",
        nargs="+",
        default=None,
        help="map specs (files, folders, id lists, generated:SEED); default: HouseExpo train maps",
    )
    p.add_argument("--total-steps", type=int, default=None, help="environment steps (frontier decisions)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument(
        "--init-weights",
        default=None,
        metavar="PATH",
        help="start a new run from saved dgcnn weights (e.g. src/frontier4d/weights/dgcnn.safetensors)",
    )
    p.add_argument(
        "--dead-ends",
        action="store_true",
        help="dgcnn: act and bootstrap only over the frontier rows the dead-end rules keep, as the shipped "
        "policy acts (NetConfig.action_mask; a new run only)",
    )
    p.add_argument("--device", default="auto", help="auto | cpu | cuda")
    p.add_argument("--seed", type=int, default=None, help="run seed (default 0; a resumed run keeps its own)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a DQNConfig field, e.g. --set n_step=3 (JSON values)",
    )
    p.add_argument(
        "--pretrain-demos",
        type=int,
        default=None,
        metavar="N",
        help="DQfD warm start: collect N greedy-teacher transitions first (DQNConfig.pretrain_demos)",
    )
    p.add_argument(
        "--pretrain-updates",
        type=int,
        default=None,
        metavar="M",
        help="DQfD warm start: M TD + margin-loss updates on the demonstrations before online "
        "learning (DQNConfig.pretrain_updates)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_run)


def check_run_folder(out: Path, resume: bool) -> None:
    """Refuse an ``--out`` that is a file, cannot be created, or (without --resume) already holds a run,
    before anything is written there."""
    folder = RunFolder(out)
    folder.check_can_create()
    if not resume:
        folder.check_new(CONFIG_JSON)


def check_maps_for_training(maps: list[str], explicit: bool, tag: str, quiet: bool = False) -> None:
    """Every check a training command runs on its maps before it writes anything: there are some, none is
    a test-split map, each loads and fits the robot; prints what it trains on (unless ``quiet``)."""
    if not maps:
        raise MapError("no training maps")
    if not quiet:
        print(f"[{tag}] {describe_train_maps(maps, explicit=explicit)}", file=sys.stderr, flush=True)
    check_not_test_split(maps)
    check_train_maps(maps)


def check_train_maps(maps: list[str]) -> None:
    """Load every training map once and check the robot fits somewhere, so a bad map fails before the
    run folder is written (the env loads maps lazily, deep inside the first episode)."""

    cfg = SimConfig()
    for spec in maps:
        Simulator(load_map(spec, meter2pixel=cfg.meter2pixel), cfg, np.random.default_rng(0))


RENAMED_SETUPS: dict[str, str] = {"ctour": "tour-committed", "stour": "tour-pieces"}
"""The ``--config`` setups named after a tour planner before, by their names now (``frontier4d.nets``'
presets; the ``config.json`` of an older run records the old name)."""


def saved_setup(saved: dict) -> str:
    """The ``--config`` a saved run was started with (``config.json``'s ``setup``), by its name now."""
    setup = saved.get("setup") or "default"
    return RENAMED_SETUPS.get(setup, setup)


def check_resume_arguments(args: argparse.Namespace, saved: dict, maps: list[str]) -> None:
    """A resumed run goes on under its own config.json: a --maps, --config, --seed, --set (other than
    total_steps) or --init-weights that would change it is a ConfigError, never silently ignored; the
    values it was started with may be given again."""
    clashes = []
    if args.maps and resolve_map_specs(args.maps) != maps:
        clashes.append(f"--maps (it trains on its {len(maps)} saved maps)")
    setup = saved_setup(saved)
    if args.config is not None and args.config != setup:
        clashes.append(f"--config {args.config} (it is a --config {setup} run)")
    if args.seed is not None and args.seed != int(saved["seed"]):
        clashes.append(f"--seed {args.seed} (its seed is {saved['seed']})")
    saved_dqn = saved.get("dqn_config") if isinstance(saved.get("dqn_config"), dict) else {}
    changed = []
    for item in args.set:
        k, _, raw = item.partition("=")
        if k != "total_steps" and (k not in saved_dqn or saved_dqn[k] != set_value(raw)):
            changed.append(k)
    if changed:
        clashes.append(f"--set {', '.join(sorted(set(changed)))} (its config.json holds other values)")
    if args.init_weights is not None:
        clashes.append("--init-weights (its weights are in its checkpoints)")
    if clashes:
        raise ConfigError(
            f"--resume: {args.out} goes on as it was started; these would change it: {'; '.join(clashes)}. "
            "Leave them out, or start a new run in another --out"
        )


def _run(args: argparse.Namespace) -> int:
    # lazy: torch loads only when this command runs, not for every `frontier4d` call
    from frontier4d.learning.training import read_run_config, train
    from frontier4d.nets.weights import resolve_device

    algo = getattr(args, "algo", "dgcnn")
    out = Path(args.out)
    if args.seed is not None:
        check_int("--seed", args.seed, 0)  # like every argument, checked before config.json is written
    if args.total_steps is not None:
        check_int("--total-steps", args.total_steps, 1)
    check_run_folder(out, args.resume)
    resolve_device(args.device)  # a bad --device fails before the run folder is written
    if getattr(args, "dead_ends", False) and (args.resume or algo != "dgcnn"):
        raise ConfigError(
            "--dead-ends sets the network of a new dgcnn run; a resumed run keeps its own"
            if args.resume
            else f"--dead-ends is for --algo dgcnn, not {algo}"
        )
    if args.resume:
        saved = read_run_config(out)
        maps = saved.get("maps") or default_train_maps()
        if saved.get("algo", "dgcnn") != algo:
            raise ConfigError(
                f"--resume: {out} was trained with --algo {saved.get('algo', 'dgcnn')}, not {algo}"
            )
        check_resume_arguments(args, saved, maps)
        args.config, args.seed = saved_setup(saved), int(saved["seed"])
    else:
        maps = resolve_map_specs(args.maps) if args.maps else default_train_maps()
        args.config = args.config or "default"
        args.seed = 0 if args.seed is None else args.seed
    check_maps_for_training(maps, bool(args.maps), "train", args.quiet)
    if algo == "dgcnn":
        # lazy: torch loads only when this command runs
        from frontier4d.learning.dqn import DQNLearner

        net_cfg, dqn_cfg = run_configs(args.config)
        if args.dead_ends:
            net_cfg = dataclasses.replace(net_cfg, action_mask="dead_ends")
        learner_cls, env_factory = DQNLearner, make_env_factory(maps)
    else:
        # lazy: torch loads only when this command runs
        from frontier4d.learning import cnn_learner, weight_learner

        setup = {"weight": weight_learner.training_setup, "cnn": cnn_learner.training_setup}[algo]
        learner_cls, net_cfg, dqn_cfg, env_factory = setup(args.config, maps)
    dqn_cfg = apply_set(dqn_cfg, args.set)
    if args.total_steps is not None:
        dqn_cfg = dataclasses.replace(dqn_cfg, total_steps=args.total_steps)
    pre = {
        k: v
        for k, v in (("pretrain_demos", args.pretrain_demos), ("pretrain_updates", args.pretrain_updates))
        if v is not None
    }
    if pre:
        if args.resume:
            raise ConfigError("--pretrain-demos / --pretrain-updates cannot change a resumed run")
        dqn_cfg = dataclasses.replace(dqn_cfg, **pre).validate()

    def progress(rec: dict) -> None:
        if args.quiet:
            return
        if rec["kind"] == "episode":
            print(
                f"[episode {rec['episode']}] step {rec['step']} return {rec['return']:.2f} "
                f"explored {rec.get('explored_ratio') or 0:.2f} path {rec.get('path_length_m') or 0:.1f} m",
                flush=True,
            )
        elif rec["kind"] == "train":
            ups = rec.get("updates_per_s")
            print(
                f"[train] step {rec['step']} env steps/s {rec['env_steps_per_s']:.2f} updates/s "
                f"{ups if ups is None else round(ups, 2)} loss {rec.get('loss')} "
                f"points {rec['mean_points']:.0f}",
                flush=True,
            )
        elif rec["kind"] == "demo_episode":
            print(
                f"[demo {rec['episode']}] {rec['demo_steps']} transitions, "
                f"path {rec.get('path_length_m') or 0:.1f} m",
                flush=True,
            )
        elif rec["kind"] == "pretrain":
            print(
                f"[pretrain] update {rec['update']} loss {rec['loss']:.4f} margin {rec['margin_loss']} "
                f"updates/s {rec['updates_per_s']:.2f}",
                flush=True,
            )

    RunFolder(out).create()  # every input is checked; now the run folder may be made
    res = train(
        env_factory,
        out,
        net_config=net_cfg,
        config=dqn_cfg,
        seed=args.seed,
        device=args.device,
        resume=args.resume,
        progress=progress,
        run_info={"maps": maps, "setup": args.config},
        learner_cls=learner_cls,
        init_weights=args.init_weights,
    )
    print(json.dumps(res))
    return 0
