"""``run.json`` of an evaluation: the seed, environment, maps and policies a run was made with, checked
on resume (the first difference is named)."""

from __future__ import annotations

import json
import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from frontier4d import __version__
from frontier4d.config import EnvConfig, to_dict, with_recorded_before
from frontier4d.evaluation.jobs import MapEntry
from frontier4d.evaluation.records import (
    EPISODES_CSV,
    RUN_JSON,
    EvaluationError,
    read_episodes,
    read_run_record,
)
from frontier4d.evaluation.starts import starts_record
from frontier4d.runs import RunFolder, first_difference, git_commit

# -------------------------------------------------------------------------------------------- run.json


def _jsonable(x: Any) -> Any:
    return json.loads(json.dumps(x, default=str))


def check_run_json(
    out_dir: Path,
    seed: int,
    env_config: EnvConfig,
    entries: list[MapEntry],
    policies: list[str],
    trials: int,
    policy_kwargs: dict[str, dict],
    starts: Mapping[str, Sequence] | None = None,
) -> None:
    """Create ``run.json`` or check that this run is compatible with the one recorded there (a run
    from given ``starts`` records them; a resume must give the same)."""

    path = Path(out_dir) / RUN_JSON
    cfg = _jsonable(to_dict(env_config))
    maps = {e.name: map_record(e) for e in entries}
    kwargs = _jsonable(policy_kwargs)
    given = _jsonable(starts_record(starts))
    if not path.exists() and read_episodes(out_dir / EPISODES_CSV):
        raise EvaluationError(
            f"{out_dir / EPISODES_CSV} holds episodes but there is no {RUN_JSON} saying how they were run "
            "(seed, maps, configuration); restore it or use another --out folder"
        )
    old = read_run_record(path, "the run record of an evaluation", ("maps", "policy_kwargs"))
    if old is not None:
        if old.get("seed") != seed:
            raise EvaluationError(
                f"{out_dir} holds results for --seed {old.get('seed')}, not {seed}; "
                "use the same seed to resume or another --out folder"
            )
        if old.get("starts") != given:
            was = "the seeded starts" if old.get("starts") is None else "given --starts"
            now = "draws seeded starts" if given is None else "gives other --starts"
            if old.get("starts") is None:
                now = "gives --starts"
            raise EvaluationError(
                f"{out_dir} holds results from {was} ({RUN_JSON}), but this run {now}; resume with the "
                "same starts or use another --out folder"
            )
        old_cfg = with_recorded_before(old.get("env_config"))  # fields added since it was written
        if old_cfg != cfg:
            diff = first_difference(old_cfg, cfg)
            raise EvaluationError(
                f"{out_dir} holds results for another environment configuration ({diff}); "
                "use another --out folder"
            )
        for name, rec in maps.items():
            prev = old.get("maps", {}).get(name)
            if isinstance(prev, dict) and prev.get("grid_crc32") != rec["grid_crc32"]:
                raise EvaluationError(
                    f"{out_dir}: map {name!r} was recorded from {prev.get('spec')!r} with a different grid "
                    f"than {rec['spec']!r} gives now; use another --out folder"
                )
        for p, kw in kwargs.items():
            if p in old.get("policy_kwargs", {}) and old["policy_kwargs"][p] != kw:
                raise EvaluationError(
                    f"{out_dir}: policy {p!r} was recorded with {old['policy_kwargs'][p]}, "
                    f"now {kw}; use another --out folder"
                )
        maps = {**old.get("maps", {}), **maps}
        kwargs = {**old.get("policy_kwargs", {}), **kwargs}
        policies = list(old.get("policies", [])) + [p for p in policies if p not in old.get("policies", [])]
        trials = max(trials, int(old.get("trials", 0)))
    record = {
        "seed": seed,
        "trials": trials,
        "maps": maps,
        "policies": policies,
        "policy_kwargs": kwargs,
        "env_config": cfg,
        **({} if given is None else {"starts": given}),
        "frontier4d_version": __version__,
        "git_revision": git_commit(),
    }
    RunFolder(out_dir, error=EvaluationError).write_record(RUN_JSON, record)


def map_record(e: MapEntry) -> dict[str, Any]:
    """What ``run.json`` keeps of a map: where it came from and a fingerprint of its grid (a resumed run
    may name the same map differently, e.g. by HouseExpo id instead of path, but not change it)."""
    grid = np.ascontiguousarray(e.occ_map.grid, dtype=np.uint8)
    return {
        "spec": e.spec,
        "shape": list(grid.shape),
        "resolution_m": float(e.occ_map.resolution_m),
        "grid_crc32": zlib.crc32(repr((grid.shape, float(e.occ_map.resolution_m))).encode() + grid.tobytes()),
    }
