"""Scalability study: decision time and memory against map size (paper Sec. V-C, "Scalability Study").

The paper argues that the point-cloud state scales with the number of contour cells, not with the map's
pixel count. :func:`scalability_study` measures it on generated floor plans
(:func:`frontier4d.maps.generate_floorplan` with size ``S x S``): for every size it runs a few seeded
episodes of one policy and, for each of their first ``decisions`` decisions, measures

* ``state_ms``: wall time of :func:`frontier4d.mapping.build_state` on the simulator's current belief (the
  C-space map, modified Dijkstra, frontier / obstacle sets and 4D cloud; exactly the call the environment
  makes after every decision, re-run here so it can be timed on its own);
* ``act_ms``: wall time of ``policy.act(obs)`` on the environment's observation;
* ``decision_ms`` = ``state_ms + act_ms`` (the per-decision compute cost, excluding driving the robot);
* ``tracemalloc_peak_mib``: the largest Python/numpy heap growth (``tracemalloc`` peak above the level
  before the call) during one state build + act, measured in a second, untimed repetition of the same
  calls (tracing slows allocation). numpy arrays are traced; memory allocated inside numba kernels and by
  torch is **not** (neither reports to ``tracemalloc``);
* ``rss_growth_mib``: growth of the process's peak resident set size (``resource.getrusage`` ``ru_maxrss``)
  over the whole size (map generation, simulator, episodes). It is a high-water mark of the process, so it
  only shows memory beyond what earlier (smaller) sizes already used; sizes run in ascending order.

Times are medians over all measured decisions of a size (``*_p90`` the 90th percentile). One CSV row per
(policy, size) goes to ``out_dir/scalability.csv``; existing rows are kept and (policy, size) pairs already
there are skipped (resumable); ``out_dir/scalability.png`` plots every row.

**Resuming.** ``out_dir/scalability.json`` records the settings the rows were measured with (seed,
episodes, decisions, max points, the environment configuration, and each policy's keyword arguments such
as its checkpoint); a rerun into the same folder with other settings is refused with a message naming
the first differing one, so rows measured differently never mix. A folder written before the record
existed (a ``scalability.csv`` and no ``scalability.json``) resumes as before when its rows' own ``seed``
and ``episodes`` columns agree with this run, and is refused when they do not; its decisions, max points
and checkpoints cannot be known from the rows, so they are not checked. The record is written with the
first new row. The folder is created before any work (a bad ``--out`` fails at once) but removed again
when the run fails before writing anything into it.

**Smallest size.** Below :data:`MIN_SIZE` (54) cells per side a generated plan is one room (whatever the
seed) that the start scan, from some start poses, explores completely, leaving no decision to measure;
54 is the smallest size where no start pose of that room does (checked over every start cell).
"""

from __future__ import annotations

import dataclasses
import json
import resource
import sys
import time
import tracemalloc
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from frontier4d import __version__
from frontier4d.config import MAX_TRIALS, EnvConfig, check_int, to_dict
from frontier4d.env import ExploreEnv
from frontier4d.errors import ConfigError
from frontier4d.evaluation.records import EvaluationError, read_stream_csv
from frontier4d.mapping import build_state
from frontier4d.maps import generate_floorplan
from frontier4d.maps.occupancy import MAX_MAP_CELLS
from frontier4d.policies import make_policy
from frontier4d.runs import CsvStream, RunFolder, first_difference
from frontier4d.viz.scalability import plot_scalability

SCALABILITY_CSV = "scalability.csv"
SCALABILITY_PNG = "scalability.png"
SCALABILITY_JSON = "scalability.json"
DEFAULT_SIZES = "256,512,1024,2048"
DEFAULT_MAX_POINTS = 1 << 15
MIN_SIZE = 54
"""Smallest map size (cells per side) that always gives a decision to measure (module docstring)."""
COLUMNS: tuple[str, ...] = (
    "policy",
    "size",
    "height",
    "width",
    "cells",
    "free_cells",
    "episodes",
    "decisions",
    "state_ms_median",
    "state_ms_p90",
    "act_ms_median",
    "act_ms_p90",
    "decision_ms_median",
    "decision_ms_p90",
    "n_points_median",
    "n_points_max",
    "tracemalloc_peak_mib",
    "rss_growth_mib",
    "map",
    "seed",
    "wall_s",
)


def parse_sizes(text: str | Iterable[int]) -> list[int]:
    """``"256,512"`` or ``[256, 512]`` -> ascending distinct sizes (cells per side, each >= :data:`MIN_SIZE`
    and within the map size limit)."""

    items = text.split(",") if isinstance(text, str) else list(text)
    out = []
    for s in items:
        try:
            v = int(str(s).strip())
        except ValueError:
            raise ConfigError(f"map size {s!r} is not an integer number of cells") from None
        if v < MIN_SIZE:
            raise ConfigError(
                f"map size {v} is too small (at least {MIN_SIZE} cells per side: a smaller plan is one room "
                "the start scan can explore completely, leaving no decision to measure)"
            )
        if v * v > MAX_MAP_CELLS:
            raise ConfigError(
                f"map size {v} is too large ({v}x{v} cells exceeds the limit of {MAX_MAP_CELLS:,})"
            )
        out.append(v)
    if not out:
        raise ConfigError("no map size given (e.g. --sizes 256,512,1024,2048)")
    return sorted(set(out))


def _maxrss_mib() -> float:
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    return kib / 1024.0


def _env_config(max_points: int) -> EnvConfig:
    return dataclasses.replace(EnvConfig(), max_points=max_points)


def _build(env: Any) -> Any:

    sim = env.sim
    return build_state(
        sim.belief,
        sim.robot_cell,
        sim.start_frame,
        sim.resolution_m,
        env.config.state,
        env.config.sim.robot_radius_m,
    )


def measure_size(
    size: int,
    policy_name: str,
    episodes: int,
    decisions: int,
    seed: int,
    policy_kwargs: dict | None = None,
    max_points: int = DEFAULT_MAX_POINTS,
) -> dict[str, Any]:
    """One row of the study: ``episodes`` seeded episodes of ``policy_name`` on ``generated:seed`` at
    ``size x size`` cells, their first ``decisions`` decisions measured (module docstring)."""

    t_all = time.perf_counter()
    rss0 = _maxrss_mib()
    occ = generate_floorplan(seed, (size, size))
    config = _env_config(max_points)
    env = ExploreEnv(maps=[occ], config=config)
    policy = make_policy(policy_name, **(policy_kwargs or {}))
    state_ms: list[float] = []
    act_ms: list[float] = []
    n_points: list[int] = []
    peak = 0
    for e in range(episodes):
        obs, info = env.reset(seed=seed * 1000 + e, options={"map": occ})
        policy.reset(env, seed=seed * 1000 + e)
        for _ in range(decisions):
            if env.state.n_frontier == 0:
                break
            t0 = time.perf_counter()
            _build(env)
            t1 = time.perf_counter()
            action = policy.act(obs)
            t2 = time.perf_counter()
            state_ms.append((t1 - t0) * 1e3)
            act_ms.append((t2 - t1) * 1e3)
            n_points.append(int(len(env.state.points)))
            tracemalloc.start()
            try:
                base = tracemalloc.get_traced_memory()[0]
                _build(env)
                policy.act(obs)
                peak = max(peak, tracemalloc.get_traced_memory()[1] - base)
            finally:
                tracemalloc.stop()
            obs, _r, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
    if not state_ms:
        raise EvaluationError(f"size {size}: no decision was measured (the start scan explored the map)")
    s, a = np.asarray(state_ms), np.asarray(act_ms)
    d = s + a
    return {
        "policy": policy_name,
        "size": size,
        "height": occ.grid.shape[0],
        "width": occ.grid.shape[1],
        "cells": int(occ.grid.size),
        "free_cells": int((occ.grid == 0).sum()),
        "episodes": episodes,
        "decisions": int(len(s)),
        "state_ms_median": float(np.median(s)),
        "state_ms_p90": float(np.percentile(s, 90)),
        "act_ms_median": float(np.median(a)),
        "act_ms_p90": float(np.percentile(a, 90)),
        "decision_ms_median": float(np.median(d)),
        "decision_ms_p90": float(np.percentile(d, 90)),
        "n_points_median": float(np.median(n_points)),
        "n_points_max": int(max(n_points)),
        "tracemalloc_peak_mib": peak / 2**20,
        "rss_growth_mib": max(0.0, _maxrss_mib() - rss0),
        "map": occ.name,
        "seed": seed,
        "wall_s": round(time.perf_counter() - t_all, 3),
    }


def read_scalability(
    path: str | Path, *, repair: bool = False, advise: bool | None = None
) -> list[dict[str, str]]:
    """Rows of a ``scalability.csv`` (string dicts; a torn last line is dropped, and with ``repair`` cut
    off, so appending continues cleanly; ``advise``: as for
    :func:`~frontier4d.evaluation.records.read_stream_csv`)."""
    return read_stream_csv(
        Path(path),
        COLUMNS,
        repair=repair,
        kind="a scalability file",
        row_ok=lambda r: r["size"].isdigit(),
        advise=advise,
    )


def _settings(
    episodes: int, decisions: int, seed: int, max_points: int, policy: str, policy_kwargs: dict | None
) -> dict[str, Any]:
    return json.loads(
        json.dumps(
            {
                "seed": seed,
                "episodes": episodes,
                "decisions": decisions,
                "max_points": max_points,
                "env_config": to_dict(_env_config(max_points)),
                "policy_kwargs": {policy: dict(policy_kwargs or {})},
            },
            default=str,
        )
    )


def _refuse(out: Path, what: str) -> EvaluationError:
    return EvaluationError(
        f"{out} holds scalability rows measured with {what}; use the same settings to resume or another --out"
    )


def _check_settings(out: Path, settings: dict[str, Any], policy: str) -> dict[str, Any] | None:
    """EvaluationError naming the first setting in which ``settings`` differ from those recorded in
    ``out`` (``scalability.json``, or for an older folder without it, its rows' seed and episodes);
    returns the record, None when there is none (or no row it speaks for), or :data:`LEGACY` for an
    older folder with rows but no record. Writes nothing."""

    if not out.is_dir():
        return None
    rows = read_scalability(out / SCALABILITY_CSV, advise=True)
    if not rows:  # a record without rows (the csv deleted) binds nothing
        return None
    folder = RunFolder(out, "scalability folder", EvaluationError)
    old = folder.read_record(SCALABILITY_JSON, "the record of a scalability run", ("policy_kwargs",))
    if old is None:
        for r in rows:
            for key in ("seed", "episodes"):
                if r[key] != str(settings[key]):
                    raise _refuse(out, f"{key}={r[key]} (its {SCALABILITY_CSV} rows), not {settings[key]}")
        return LEGACY
    for key in ("seed", "episodes", "decisions", "max_points"):
        if old.get(key) != settings[key]:
            raise _refuse(out, f"{key}={old.get(key)!r}, not {settings[key]!r} ({SCALABILITY_JSON})")
    if old.get("env_config") != settings["env_config"]:
        diff = first_difference(old.get("env_config"), settings["env_config"])
        raise _refuse(out, f"another environment configuration ({diff}; {SCALABILITY_JSON})")
    prev = old.get("policy_kwargs", {}).get(policy)
    now = settings["policy_kwargs"][policy]
    if prev is not None and prev != now:
        raise _refuse(out, f"policy {policy!r} options {prev}, not {now} ({SCALABILITY_JSON})")
    return old


LEGACY: dict[str, Any] = {"legacy": True}
"""What :func:`_check_settings` returns for an older folder, with rows but no ``scalability.json``: its
decisions, max points and options cannot be known, so no record is written for it (one would claim
this run's settings for rows measured with others) and later runs are checked as this one was."""


def _write_record(out: Path, settings: dict[str, Any], old: dict[str, Any] | None) -> None:

    if old is LEGACY:
        return
    kwargs = {**(old or {}).get("policy_kwargs", {}), **settings["policy_kwargs"]}
    record = {**settings, "policy_kwargs": kwargs, "frontier4d_version": __version__}
    if old is not None and {k: old.get(k) for k in record} == record:
        return
    RunFolder(out, "scalability folder", EvaluationError).write_record(SCALABILITY_JSON, record)


def check_resume(
    out_dir: str | Path,
    policy: str = "greedy",
    episodes: int = 2,
    decisions: int = 5,
    seed: int = 0,
    policy_kwargs: dict | None = None,
    max_points: int = DEFAULT_MAX_POINTS,
) -> None:
    """The checks of :func:`scalability_study` on its arguments and on what ``out_dir`` already holds,
    without measuring or writing anything (ConfigError / EvaluationError with one clear message)."""
    _checked_settings(out_dir, policy, episodes, decisions, seed, policy_kwargs, max_points)


def _checked_settings(
    out_dir: str | Path,
    policy: str,
    episodes: int,
    decisions: int,
    seed: int,
    policy_kwargs: dict | None,
    max_points: int,
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    episodes = check_int("episodes", episodes, 1, MAX_TRIALS)
    decisions = check_int("decisions", decisions, 1)
    seed = check_int("seed", seed, 0)
    max_points = check_int("max_points", max_points, 1)
    _env_config(max_points).validate()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise EvaluationError(f"{out} exists and is not a folder (--out needs a folder)")
    settings = _settings(episodes, decisions, seed, max_points, policy, policy_kwargs)
    return settings, _check_settings(out, settings, policy)


def _missing_folders(path: Path) -> list[Path]:
    """``path`` and its ancestors that do not exist yet, deepest first."""
    out = []
    p = path.absolute()
    while not p.exists() and p != p.parent:
        out.append(p)
        p = p.parent
    return out


def scalability_study(
    sizes: str | Iterable[int],
    policy: str = "greedy",
    out_dir: str | Path = "scalability",
    episodes: int = 2,
    decisions: int = 5,
    seed: int = 0,
    policy_kwargs: dict | None = None,
    figure: bool = True,
    progress: bool = False,
    max_points: int = DEFAULT_MAX_POINTS,
) -> Path:
    """Measure every size for ``policy`` and append the rows to ``out_dir/scalability.csv`` (skipping
    (policy, size) pairs already there); redraw ``out_dir/scalability.png``. Returns ``out_dir``.

    A rerun into a folder whose rows were measured with other settings (``seed``, ``episodes``,
    ``decisions``, ``max_points``, this policy's ``policy_kwargs``) is refused (module docstring)."""
    size_list = parse_sizes(sizes)
    settings, old = _checked_settings(out_dir, policy, episodes, decisions, seed, policy_kwargs, max_points)

    make_policy(policy, **(policy_kwargs or {}))  # unknown names / missing weights fail here, once
    made = _missing_folders(Path(out_dir))
    out = RunFolder(out_dir, "scalability folder", EvaluationError).create().path
    try:
        _measure_into(out, size_list, policy, policy_kwargs, progress, settings, old)
    except BaseException:
        for d in made:  # what this run created and left empty (e.g. the first size failed)
            try:
                d.rmdir()
            except OSError:
                break
        raise
    if figure:
        plot_scalability(read_scalability(out / SCALABILITY_CSV), out / SCALABILITY_PNG)
    return out


def _measure_into(
    out: Path,
    size_list: list[int],
    policy: str,
    policy_kwargs: dict | None,
    progress: bool,
    settings: dict[str, Any],
    old: dict[str, Any] | None,
) -> None:
    """Measure the sizes not in ``out`` yet with the checked ``settings`` (:func:`_checked_settings`:
    seed, episodes, decisions, max points), appending one row each."""
    episodes, decisions = settings["episodes"], settings["decisions"]
    seed, max_points = settings["seed"], settings["max_points"]
    path = out / SCALABILITY_CSV
    done = {(r["policy"], int(r["size"])) for r in read_scalability(path, repair=True)}
    warm = recorded = False
    for size in size_list:
        if (policy, size) in done:
            continue
        if not warm:  # imports and numba compilation out of the first size's time and RSS growth
            measure_size(64, policy, 1, 1, seed, policy_kwargs, max_points)
            warm = True
        row = measure_size(size, policy, episodes, decisions, seed, policy_kwargs, max_points)
        if not recorded:  # with the first new row: a run that measured nothing leaves no record
            _write_record(out, settings, old)
            recorded = True
        with CsvStream(path, COLUMNS) as rows:
            rows.write_cells([repr(row[c]) if isinstance(row[c], float) else row[c] for c in COLUMNS])
        if progress:
            print(
                f"scalability: {policy} {size}x{size}: {row['decision_ms_median']:.1f} ms/decision "
                f"(state {row['state_ms_median']:.1f}, act {row['act_ms_median']:.1f}), "
                f"{row['n_points_median']:.0f} points",
                file=sys.stderr,
            )
