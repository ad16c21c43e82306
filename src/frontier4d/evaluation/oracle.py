"""The oracle over an evaluation's starts (:func:`run_oracle`, resumable ``oracle.csv`` + ``oracle.json``)
and the path / oracle ratio tables (:func:`ratio_table`). The tour itself is
:func:`frontier4d.planning.coverage.oracle_tour`."""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from frontier4d import interrupt
from frontier4d.config import MAX_TRIALS, EnvConfig, SimConfig, check_int, to_dict, with_recorded_before
from frontier4d.evaluation.jobs import Backend, build_jobs, load_maps
from frontier4d.evaluation.records import (
    EPISODES_CSV,
    RUN_JSON,
    EvaluationError,
    csv_cell,
    existing_folder,
    markdown_table,
    outcome_row_ok,
    output_folder,
    read_episodes,
    read_stream_csv,
    safe_name,
)
from frontier4d.evaluation.run_record import map_record
from frontier4d.evaluation.starts import check_starts, starts_record, trials_and_starts
from frontier4d.evaluation.workers import init_pool_worker, refuse_in_worker_bootstrap, run_pool
from frontier4d.planning.coverage import DEFAULT_SPACING_M, check_oracle_args, oracle_tour
from frontier4d.runs import RunFolder, atomic_savez, record_differences
from frontier4d.viz.scalability import plot_ratio_distribution

ORACLE_CSV = "oracle.csv"
ORACLE_JSON = "oracle.json"
RATIO_CSV = "oracle_ratio.csv"
RATIO_MD = "oracle_ratio.md"


# ---------------------------------------------------------------------------------- batch: oracle.csv

ORACLE_COLUMNS: tuple[str, ...] = (
    "map",
    "trial",
    "seed",
    "start_x_m",
    "start_y_m",
    "start_theta_rad",
    "success",
    "length_m",
    "coverage",
    "start_coverage",
    "n_viewpoints",
    "n_candidates",
    "method",
    "setcover_m",
    "costaware_m",
    "spacing_m",
    "wall_s",
    "error",
)
"""Columns of ``oracle.csv``: one row per (map, trial); ``success`` = the target coverage was reached,
``length_m`` the bound (the shorter variant, named by ``method``), ``setcover_m`` / ``costaware_m`` the
length of each variant; the start pose is the one ``frontier4d evaluate`` uses for (seed, map, trial)."""


_ORACLE_NUMBERS = ("seed", "start_x_m", "start_y_m", "start_theta_rad", "length_m", "coverage")
_ORACLE_NUMBERS += ("start_coverage", "n_viewpoints", "n_candidates", "setcover_m", "costaware_m")
_ORACLE_NUMBERS += ("spacing_m", "wall_s")


def _oracle_ok(row: dict[str, str]) -> bool:
    """A row :func:`read_oracle` keeps (:func:`~frontier4d.evaluation.records.outcome_row_ok`)."""
    return outcome_row_ok(row, _ORACLE_NUMBERS, "length_m")


def read_oracle(path: str | Path, *, repair: bool = False) -> list[dict[str, str]]:
    """Rows of an ``oracle.csv`` (string dicts; a torn last line, or a row whose numbers do not parse, is
    dropped)."""
    return read_stream_csv(
        Path(path), ORACLE_COLUMNS, repair=repair, kind="an oracle file", row_ok=_oracle_ok
    )


@dataclass(frozen=True)
class _OracleJob:
    map_name: str
    trial: int
    seed: int
    start_pose: tuple[float, float, float]


def _oracle_row(
    occ_map: Any,
    job: _OracleJob,
    sim_config: SimConfig,
    coverage: float,
    spacing_m: float,
    tours_dir: str | None,
) -> dict[str, Any]:
    t0 = time.perf_counter()
    x, y, th = job.start_pose
    row: dict[str, Any] = {c: None for c in ORACLE_COLUMNS}
    row.update(
        map=job.map_name,
        trial=job.trial,
        seed=job.seed,
        start_x_m=x,
        start_y_m=y,
        start_theta_rad=th,
        success=False,
        spacing_m=float(spacing_m),
    )
    try:
        tour = oracle_tour(occ_map, job.start_pose, sim_config, coverage=coverage, spacing_m=spacing_m)
        row.update(
            success=tour.reached,
            length_m=tour.length_m,
            coverage=tour.coverage,
            start_coverage=tour.start_coverage,
            n_viewpoints=len(tour.order),
            n_candidates=tour.n_candidates,
            method=tour.method,
            setcover_m=tour.lengths_m.get("setcover"),
            costaware_m=tour.lengths_m.get("costaware"),
        )
        if tours_dir is not None:
            path = Path(tours_dir) / f"{safe_name(job.map_name)}__{job.trial}.npz"
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_savez(
                path,
                compressed=True,
                tour_xy=tour.tour_xy.astype(np.float32),
                start_pose=np.asarray(job.start_pose, dtype=np.float64),
            )
    except Exception as exc:  # one failing start is a recorded failure, never a crash of the batch
        interrupt.check()  # ... unless it is a Ctrl-C in disguise: then the run stops, unrecorded
        row.update(success=False, error=f"{type(exc).__name__}: {exc}"[:400])
    row["wall_s"] = round(time.perf_counter() - t0, 4)
    return row


def _oracle_worker(args: tuple) -> dict[str, Any]:
    return _oracle_row(*args)


def _check_oracle_json(out: Path, record: dict[str, Any]) -> None:
    folder = RunFolder(out, "oracle folder", EvaluationError)
    old = folder.read_record(ORACLE_JSON, "the record of an oracle run", ("maps",))
    if old is not None:
        old = {**old, "sim_config": with_recorded_before(old.get("sim_config"), "sim.")}
        diff = record_differences(old, record, ("seed", "coverage", "spacing_m", "sim_config"))
        if diff or old.get("starts") != record["starts"]:
            what = f"other settings ({'; '.join(diff)})" if diff else "other start poses"
            raise EvaluationError(
                f"{out} holds oracle tours for {what}; use the same settings to resume or another --out"
            )
        for name, fp in record["maps"].items():
            prev = old.get("maps", {}).get(name)
            if prev is not None and prev != fp:
                raise EvaluationError(
                    f"{out}: map {name!r} was recorded with a different grid; use another --out folder"
                )
        record = {
            **record,
            "maps": {**old.get("maps", {}), **record["maps"]},
            "trials": max(int(old.get("trials", 0)), record["trials"]),
        }
    folder.write_record(ORACLE_JSON, record)


def run_oracle(
    maps: Iterable[Any],
    trials: int | None,
    seed: int,
    workers: int = 1,
    out_dir: str | Path = "oracle_out",
    sim_config: SimConfig = SimConfig(),  # noqa: B008
    coverage: float = 0.95,
    spacing_m: float = DEFAULT_SPACING_M,
    progress: bool = True,
    *,
    backend: Any = None,
    starts: Any = None,
) -> Path:
    """The oracle tour of every (map, trial) start of an evaluation run; streams ``out_dir/oracle.csv``.

    Start poses are exactly those of :func:`frontier4d.evaluation.evaluate` with the same ``seed``, maps and
    simulator settings (the harness's own job builder and start sampler draw them). Re-running with the
    same ``out_dir`` skips the (map, trial) pairs already recorded; other seeds, coverage, spacing or
    simulator settings are refused. Tours (viewpoints in visiting order) go to ``out_dir/tours/``.
    ``starts``: the evaluation's given start poses (as :func:`~frontier4d.evaluation.evaluate` takes them,
    ``trials`` None), instead of the seeded draws.
    """

    backend = backend or Backend()
    trials, starts = trials_and_starts(trials, starts, MAX_TRIALS)
    refuse_in_worker_bootstrap("run_oracle()")
    workers = check_int("workers", workers, 1)
    seed = check_int("seed", seed, 0)
    check_oracle_args(coverage, spacing_m, sim_config)
    env_config = EnvConfig(sim=sim_config)
    entries = load_maps(maps, env_config, backend)
    if starts is not None:
        starts = check_starts(starts, {e.name: e.occ_map for e in entries}, sim_config, MAX_TRIALS)
    folder = RunFolder(out_dir, "oracle folder", EvaluationError).create()
    out = folder.path
    _check_oracle_json(
        out,
        {
            "seed": seed,
            "trials": trials,
            "coverage": float(coverage),
            "spacing_m": float(spacing_m),
            "sim_config": json.loads(json.dumps(to_dict(sim_config))),
            "starts": starts_record(starts),
            "maps": {e.name: map_record(e)["grid_crc32"] for e in entries},
        },
    )
    csv_path = out / ORACLE_CSV
    done = {(r["map"], int(r["trial"])) for r in read_oracle(csv_path, repair=True)}
    occ = {e.name: e.occ_map for e in entries}
    jobs = [
        _OracleJob(j.map_name, j.trial, seed, j.start_pose)
        for j in build_jobs(entries, ["oracle"], trials, seed, env_config, backend, None, starts)
        if (j.map_name, j.trial) not in done
    ]
    if not jobs:
        return out
    from tqdm import tqdm

    tours = str(out / "tours")
    args = [(occ[j.map_name], j, sim_config, float(coverage), float(spacing_m), tours) for j in jobs]
    bar = tqdm(total=len(jobs), file=sys.stderr, disable=not progress, desc="oracle", unit="tour")
    with interrupt.installed(), folder.append_csv(ORACLE_CSV, ORACLE_COLUMNS) as rows:

        def record(row: dict[str, Any]) -> None:
            rows.write_cells([csv_cell(row[c]) for c in ORACLE_COLUMNS])
            bar.update(1)
            interrupt.check()  # a Ctrl-C swallowed during the tour stops the run here

        try:
            if workers == 1 or len(jobs) == 1:
                for a in args:
                    record(_oracle_row(*a))
            else:
                # rows in the order the tours finish; workers ignore Ctrl-C and are terminated on one
                n_proc = min(workers, len(jobs))
                run_pool(_oracle_worker, args, n_proc, record, init_pool_worker, (os.getpid(),))
        finally:
            bar.close()
    return out


# ----------------------------------------------------------------------------------------- ratio table

RATIO_COLUMNS: tuple[str, ...] = ("map", "policy", "n", "mean", "median", "p10", "p90", "min", "max")
"""Columns of ``oracle_ratio.csv``: statistics of path_length_m / oracle length_m over the episodes that
reached the goal and whose start has a successful oracle tour; ``map`` = ``ALL`` pools every map."""


@dataclass(frozen=True)
class RatioRow:
    map: str
    policy: str
    n: int
    mean: float
    median: float
    p10: float
    p90: float
    min: float
    max: float


def ratio_values(eval_dir: str | Path, oracle_dir: str | Path) -> dict[tuple[str, str], list[float]]:
    """``{(map, policy): [path / oracle, ...]}`` joined on (map, trial), in episode order.

    Raises:
        EvaluationError: no episodes / no oracle rows, no start in both, or an episode and its oracle row
            started from different poses (the two runs used different seeds or maps).
    """
    eval_dir = existing_folder(eval_dir, "an evaluation folder holding episodes.csv")
    oracle_dir = existing_folder(oracle_dir, "an oracle folder holding oracle.csv")
    episodes = read_episodes(eval_dir / EPISODES_CSV)
    if not episodes:
        raise EvaluationError(f"{eval_dir / EPISODES_CSV}: no episodes recorded")
    oracle = {(r["map"], int(r["trial"])): r for r in read_oracle(oracle_dir / ORACLE_CSV)}
    if not oracle:
        raise EvaluationError(
            f"{oracle_dir / ORACLE_CSV}: no oracle tours recorded (run `frontier4d oracle` first)"
        )
    check_matches_eval(eval_dir, _read_record(oracle_dir, ORACLE_JSON), oracle_dir)
    out: dict[tuple[str, str], list[float]] = {}
    if not any((e["map"], int(e["trial"])) in oracle for e in episodes):
        raise EvaluationError(
            f"{eval_dir} and {oracle_dir} share no start (map and trial): the evaluation ran on "
            f"{', '.join(sorted({e['map'] for e in episodes}))}, the oracle on "
            f"{', '.join(sorted({m for m, _ in oracle}))}"
        )
    for e in episodes:
        o = oracle.get((e["map"], int(e["trial"])))
        if o is None:
            continue
        for k in ("start_x_m", "start_y_m"):
            if "" in (e[k], o[k]) or abs(float(e[k]) - float(o[k])) > 1e-6:
                raise EvaluationError(
                    f"map {e['map']!r} trial {e['trial']}: the evaluation started at {k}={e[k]} but the "
                    f"oracle at {o[k]}; run both with the same --seed, maps and --starts"
                )
        if e["success"] != "1" or o["success"] != "1" or not float(o["length_m"]) > 0:
            continue
        out.setdefault((e["map"], e["policy"]), []).append(float(e["path_length_m"]) / float(o["length_m"]))
    return out


ORACLE_IGNORES = ("laser_noise_sigma_m", "start_rotation_scan")
"""Simulator settings the oracle sets itself (a noiseless laser, the start scan), so they may differ."""


def _read_record(folder: Path, name: str) -> dict | None:
    """The JSON object ``folder/name`` (``run.json``, ``oracle.json``), or None: absent or unreadable."""
    try:
        rec = json.loads((folder / name).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) else None


def check_matches_eval(eval_dir: Path, oracle: dict | None, oracle_dir: Path | str) -> None:
    """EvaluationError when an oracle (its ``oracle.json`` record, or the settings it is about to plan
    with: ``sim_config``, ``coverage``, ``starts``) does not fit the evaluation's ``run.json``: other
    simulator settings (laser, robot, resolution; noise and the start scan aside), a coverage other
    than the evaluation's 95% goal, or other given starts. The ratio would then compare unlike tours.
    Folders without those records are not checked here."""
    ev = _read_record(eval_dir, RUN_JSON)
    if ev is None or oracle is None or not isinstance(ev.get("env_config"), dict):
        return
    env = with_recorded_before(ev["env_config"])
    sim = with_recorded_before(oracle.get("sim_config"), "sim.")
    ev_sim = env.get("sim")
    if isinstance(ev_sim, dict) and isinstance(sim, dict):
        for key in sorted(set(ev_sim) | set(sim)):
            if key not in ORACLE_IGNORES and ev_sim.get(key) != sim.get(key):
                raise EvaluationError(
                    f"{eval_dir} ran with sim.{key}={ev_sim.get(key)!r} but the oracle tours of {oracle_dir} "
                    f"with {sim.get(key)!r}; plan them with the evaluation's `--env sim.{key}=...`"
                )
    goal, coverage = env.get("explored_ratio_goal"), oracle.get("coverage")
    if goal is not None and coverage is not None and goal != coverage:
        raise EvaluationError(
            f"{eval_dir} ran to explored_ratio_goal={goal} but the oracle tours of {oracle_dir} cover "
            f"{coverage}; plan them with `--coverage {goal}`"
        )
    if ev.get("starts") != oracle.get("starts"):
        what = "given --starts" if ev.get("starts") is not None else "the seeded starts"
        raise EvaluationError(
            f"{eval_dir} ran from {what} but the oracle tours of {oracle_dir} from other start poses; plan "
            "them with the evaluation's --starts (or none) and --seed"
        )


def _stats(m: str, p: str, v: list[float]) -> RatioRow:
    a = np.asarray(v, dtype=np.float64)
    return RatioRow(
        m,
        p,
        int(a.size),
        math.fsum(v) / a.size,  # exactly rounded: the same whatever order the episodes finished in
        float(np.median(a)),
        float(np.percentile(a, 10)),
        float(np.percentile(a, 90)),
        float(a.min()),
        float(a.max()),
    )


def ratio_table(
    eval_dir: str | Path, oracle_dir: str | Path, out_dir: str | Path | None = None, figure: bool = True
) -> list[RatioRow]:
    """Per map and policy (and pooled over maps, ``map = ALL``): mean / median / p10 / p90 of
    path length / oracle tour length on the same start. Writes ``oracle_ratio.csv``, ``oracle_ratio.md``
    and ``figures/oracle_ratio.png`` (distribution per policy) to ``out_dir`` (default ``oracle_dir``)."""
    values = ratio_values(eval_dir, oracle_dir)
    out = Path(out_dir) if out_dir is not None else Path(oracle_dir)
    maps: list[str] = []
    policies: list[str] = []
    for m, p in values:
        maps += [m] if m not in maps else []
        policies += [p] if p not in policies else []
    rows = [_stats(m, p, values[(m, p)]) for m in maps for p in policies if (m, p) in values]
    pooled = {p: [x for (m, q), v in values.items() if q == p for x in v] for p in policies}
    rows += [_stats("ALL", p, pooled[p]) for p in policies if pooled[p]]
    output_folder(out, "oracle-ratio folder")
    with open(out / RATIO_CSV, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(RATIO_COLUMNS)
        for r in rows:
            w.writerow([csv_cell(getattr(r, c)) for c in RATIO_COLUMNS])
    (out / RATIO_MD).write_text(ratio_markdown(rows), encoding="utf-8")
    if figure and rows:
        plot_ratio_distribution(pooled, out / "figures" / "oracle_ratio.png")
    return rows


def ratio_markdown(rows: list[RatioRow]) -> str:
    """The ratio table as Markdown (2 decimals)."""
    head = ["map", "policy", "n", "mean", "median", "p10", "p90", "min", "max"]
    return markdown_table(
        head, [[r.map, r.policy, str(r.n)] + [f"{getattr(r, c):.2f}" for c in head[3:]] for r in rows]
    )
