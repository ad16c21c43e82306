"""The team evaluation (issue 29, build items 5 and 6): every team planner, every team size, from the
same seeded starts, into ``episodes.csv``; then paired makespan ratios.

Trial ``t`` on map ``m`` (run seed ``S``) starts robot 0 at the single-robot evaluation's seeded start
(:mod:`frontier4d.evaluation.seeding`: the same pose, laser-noise seed and policy seed as ``frontier4d
evaluate``), and robots 1, 2, ... around it (:func:`~frontier4d.team.starts.team_start_poses`, from
``SeedSequence([S, crc32(m), t, 3])``), the same for every policy and team size (a team of ``K`` is the
team of ``K - 1`` plus one robot). A team of one is the single-robot environment bit for bit, so the
``robots = 1`` rows of a policy are its single-robot episodes.

Columns of ``episodes.csv`` (:data:`TEAM_COLUMNS`): ``robots``; ``makespan_m``, the longest robot path
when the team first knew ``EnvConfig.explored_ratio_goal`` (95%) of the reachable free space (empty
when it never did); ``team_path_m``, the robots' summed path then; ``collisions``, moves a wall refused;
``contacts``, robot pairs closer than two radii after a tick (0 by construction, counted to prove it);
``blocked_ticks``, ticks a robot waited behind a teammate; ``decision_ms_mean`` / ``decision_ms_max``,
the planner's time per decision (its ``act``, not the cloud); ``wall_s``; and the episode's identity and
outcome as in the single-robot file.

``team_summary.csv`` / ``team_summary.md`` pair every row by (map, trial) with the same policy's
``robots = 1`` row (``speedup`` = its makespan / this makespan) and with the reference policy's
``robots = 1`` row (``vs_ref`` = this makespan / the reference's; default reference ``stour``): means
and standard errors over the pairs where both reached the goal.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import inspect
import json
import math
import multiprocessing as mp
import os
import time
import traceback
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from frontier4d import interrupt
from frontier4d.config import MAX_TRIALS, RECORDED_BEFORE, EnvConfig, check_int, to_dict, with_recorded_before
from frontier4d.env import sample_start_pose
from frontier4d.errors import ConfigError, MapError
from frontier4d.evaluation.jobs import Backend, load_maps, policy_names
from frontier4d.evaluation.records import (
    EvaluationError,
    csv_cell,
    markdown_table,
    read_stream_csv,
)
from frontier4d.evaluation.seeding import trial_seeds
from frontier4d.evaluation.workers import init_pool_worker, one_torch_thread
from frontier4d.overrides import option_value
from frontier4d.policies.registry import policy_factory
from frontier4d.runs import RunFolder, git_commit, record_differences
from frontier4d.team.env import TeamConfig, TeamExploreEnv
from frontier4d.team.planners import make_team_policy, team_policy_factory
from frontier4d.team.sim import MAX_ROBOTS
from frontier4d.team.starts import team_start_poses, team_start_rng

TEAM_EPISODES_CSV = "episodes.csv"
TEAM_RUN_JSON = "team_run.json"
TEAM_SUMMARY_CSV = "team_summary.csv"
TEAM_SUMMARY_MD = "team_summary.md"
TEAM_RECORD_FORMAT = 2
"""``team_run.json``'s format: 2 since the team env reads the single robot's failed-goal settings
(``EnvConfig.blacklist_*``); a record without ``format`` is 1 (:func:`read_team_record`)."""

TEAM_COLUMNS: tuple[str, ...] = (
    "map",
    "policy",
    "robots",
    "trial",
    "seed",
    "start_x_m",
    "start_y_m",
    "start_theta_rad",
    "success",
    "makespan_m",
    "team_path_m",
    "explored_ratio",
    "decisions",
    "ticks",
    "steps",
    "collisions",
    "contacts",
    "blocked_ticks",
    "decision_ms_mean",
    "decision_ms_max",
    "wall_s",
    "termination",
    "error",
)


@dataclass(frozen=True)
class TeamJob:
    """One episode: ``policy`` with ``robots`` robots from trial ``trial``'s starts on ``map_name``."""

    map_name: str
    policy: str
    robots: int
    trial: int
    seed: int
    start_poses: tuple[tuple[float, float, float], ...]
    env_seed: int
    policy_seed: int

    @property
    def key(self) -> tuple[str, str, int, int]:
        return (self.map_name, self.policy, self.robots, self.trial)


def robots_list(robots: Any) -> list[int]:
    """``robots`` (an int, ``"1,2,4"`` or a list) as sorted distinct team sizes in 1 .. MAX_ROBOTS."""
    items = (
        robots.split(",") if isinstance(robots, str) else robots if isinstance(robots, Sequence) else [robots]
    )
    out = []
    for v in items:
        try:
            k = int(str(v).strip()) if not isinstance(v, bool) else None
        except ValueError:
            k = None
        if k is None or not 1 <= k <= MAX_ROBOTS:
            raise ConfigError(f"--robots takes team sizes 1 to {MAX_ROBOTS} (e.g. 1,2,3,4), got {v!r}")
        out.append(k)
    if not out:
        raise ConfigError("--robots needs at least one team size")
    return sorted(set(out))


def build_team_jobs(
    maps: Mapping[str, Any],
    policies: list[str],
    robots: list[int],
    trials: int,
    seed: int,
    env_config: EnvConfig,
    team: TeamConfig,
) -> list[TeamJob]:
    """All episodes, trial-major (module docstring for the starts)."""
    jobs = []
    for t in range(trials):
        for name, occ in maps.items():
            ts = trial_seeds(seed, name, t)
            base = sample_start_pose(occ, env_config.sim, ts.start_rng())
            poses = team_start_poses(
                occ,
                env_config.sim,
                base,
                max(robots),
                team_start_rng(seed, name, t),
                team.start_radius_m,
                team.start_gap_m,
            )
            for k in robots:
                for p in policies:
                    start = tuple(tuple(float(v) for v in q) for q in poses[:k])
                    jobs.append(TeamJob(name, p, k, t, seed, start, ts.env_seed, ts.policy_seed))
    return jobs


def run_team_episode(
    job: TeamJob, occ_map: Any, env_config: EnvConfig, team: TeamConfig, policy_kwargs: Mapping[str, dict]
) -> dict[str, Any]:
    """One episode's row (an exception inside it is a recorded failure with its message)."""
    t0 = time.perf_counter()
    x, y, th = job.start_poses[0]
    row: dict[str, Any] = {c: None for c in TEAM_COLUMNS}
    row.update(
        map=job.map_name,
        policy=job.policy,
        robots=job.robots,
        trial=job.trial,
        seed=job.seed,
        start_x_m=x,
        start_y_m=y,
        start_theta_rad=th,
        success=False,
    )
    try:
        env = TeamExploreEnv(maps=[occ_map], config=env_config, team=replace(team, robots=job.robots))
        obs, info = env.reset(
            seed=job.env_seed, options={"map": occ_map, "start_poses": list(job.start_poses)}
        )
        policy = make_team_policy(job.policy, **dict(policy_kwargs.get(job.policy, {})))
        policy.reset(env, seed=job.policy_seed)
        done = env.ended
        term = trunc = False
        times = []
        while not done:
            a0 = time.perf_counter()
            action = policy.act(obs)
            times.append(time.perf_counter() - a0)
            obs, _, term, trunc, info = env.step(action)
            done = term or trunc
        success = info["makespan_m"] is not None
        row.update(
            success=success,
            makespan_m=info["makespan_m"],
            team_path_m=info["team_path_m"],
            explored_ratio=info["explored_ratio"],
            decisions=info["decisions"],
            ticks=info["ticks"],
            steps=info["steps"],
            collisions=info["collisions"],
            contacts=info["contacts"],
            blocked_ticks=info["blocked_ticks"],
            decision_ms_mean=round(1e3 * float(np.mean(times)), 3) if times else None,
            decision_ms_max=round(1e3 * float(np.max(times)), 3) if times else None,
            termination="goal" if success else ("truncated" if trunc else "no_frontier"),
        )
    except Exception as exc:  # one failing episode is a recorded failure, never a crash
        interrupt.check()
        where = traceback.extract_tb(exc.__traceback__)
        loc = f" [{Path(where[-1].filename).name}:{where[-1].lineno}]" if where else ""
        row.update(success=False, termination="error", error=f"{type(exc).__name__}: {exc}"[:400] + loc)
    row["wall_s"] = round(time.perf_counter() - t0, 3)
    return row


_STATE: dict[str, Any] = {}


def _init(maps: dict, env_config: EnvConfig, team: TeamConfig, kwargs: dict, parent: int) -> None:
    init_pool_worker(parent)
    _STATE.update(maps=maps, env_config=env_config, team=team, kwargs=kwargs)


def _work(job: TeamJob) -> dict[str, Any]:
    s = _STATE
    return run_team_episode(job, s["maps"][job.map_name], s["env_config"], s["team"], s["kwargs"])


def _key(row: Mapping[str, Any]) -> tuple[str, str, int, int]:
    return (str(row["map"]), str(row["policy"]), int(row["robots"]), int(row["trial"]))


def _row_ok(row: dict[str, str]) -> bool:
    try:
        _key(row)
    except ValueError:
        return False
    return row["success"] in ("0", "1")


def read_team_episodes(path: Path, repair: bool = False) -> list[dict[str, str]]:
    """The rows of a team ``episodes.csv`` (the last row of an episode recorded twice)."""
    rows = read_stream_csv(
        Path(path), TEAM_COLUMNS, repair=repair, kind="a team episodes file", row_ok=_row_ok
    )
    return list({_key(r): r for r in rows}.values())


def evaluate_team(
    maps: Sequence[Any],
    policies: Sequence[str],
    robots: Any = (1, 2, 3, 4),
    trials: int = 3,
    seed: int = 0,
    *,
    out_dir: str | Path,
    env_config: EnvConfig | None = None,
    team: TeamConfig | None = None,
    policy_kwargs: Mapping[str, dict] | None = None,
    workers: int = 1,
    reference: str = "stour",
    progress: bool = True,
) -> Path:
    """Run every (map, trial, team size, policy) episode not yet in ``out_dir/episodes.csv`` (streamed,
    resumable; ``team_run.json`` keeps the settings and a resume with others is refused), then write the
    paired summary (module docstring). Returns ``out_dir``."""
    policies = policy_names(list(policies))
    robots = robots_list(robots)
    check_int("trials", trials, 1, MAX_TRIALS)
    check_int("seed", seed, 0)
    check_int("workers", workers, 1)
    cfg = (env_config or EnvConfig()).validate()
    team = (team or TeamConfig()).validate()
    kwargs = {p: dict(kw) for p, kw in (policy_kwargs or {}).items()}
    for p in policies:  # a bad name or option fails here, not in every episode
        make_team_policy(p, **kwargs.get(p, {}))
    folder = RunFolder(out_dir, "output folder", EvaluationError).create()
    out = folder.path
    entries = load_maps(maps, cfg, Backend())
    occ = {e.name: e.occ_map for e in entries}
    record = {
        "format": TEAM_RECORD_FORMAT,
        "seed": seed,
        "env_config": json.loads(json.dumps(to_dict(cfg))),
        "team_config": json.loads(json.dumps(to_dict(team))),
        "maps": {e.name: e.spec for e in entries},
        "policy_kwargs": json.loads(json.dumps(kwargs, default=str)),
    }
    _check_record(folder, record, policies, robots, trials)
    path = out / TEAM_EPISODES_CSV
    done = {_key(r) for r in read_team_episodes(path, repair=True)}
    jobs = [j for j in build_team_jobs(occ, policies, robots, trials, seed, cfg, team) if j.key not in done]
    t0 = time.perf_counter()
    with folder.append_csv(TEAM_EPISODES_CSV, TEAM_COLUMNS) as stream:

        def write(row: dict[str, Any], n: int) -> None:
            stream.write_cells([csv_cell(row[c]) for c in TEAM_COLUMNS])
            if progress:
                ms = "" if row["makespan_m"] is None else f" makespan {row['makespan_m']:.1f} m"
                print(
                    f"[{n}/{len(jobs)} {time.perf_counter() - t0:.0f}s] {row['map'][:10]} {row['policy']} "
                    f"K={row['robots']} t={row['trial']}: {row['termination']}{ms}",
                    flush=True,
                )

        if workers == 1:
            with one_torch_thread():  # as in a worker process: the same speed at any --workers
                for n, job in enumerate(jobs, 1):
                    write(run_team_episode(job, occ[job.map_name], cfg, team, kwargs), n)
                    interrupt.check()
        elif jobs:
            ctx = mp.get_context("spawn")
            init = (occ, cfg, team, kwargs, os.getpid())
            with cf.ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init, initargs=init) as pool:
                for n, row in enumerate(pool.map(_work, jobs), 1):
                    write(row, n)
    write_team_summary(out, reference)
    return out


def read_team_record(path: Path) -> dict:
    """A ``team_run.json``, its ``env_config`` as the episodes were run: a field added since it was
    written gets its :data:`~frontier4d.config.RECORDED_BEFORE` value, and a record of format 1 (no
    ``format`` key: the team env then blacklisted a failed goal's whole group for good, whatever
    ``env_config`` said) gets RECORDED_BEFORE's blacklist fields, the rule it ran with."""
    try:
        rec = json.loads(Path(path).read_text(encoding="utf-8"))
        if not isinstance(rec, dict):
            raise ValueError("not a JSON object")
    except (OSError, ValueError) as exc:
        raise EvaluationError(f"{path}: unreadable ({exc}); use another output folder") from None
    env = with_recorded_before(rec.get("env_config"))
    if rec.get("format", 1) == 1 and isinstance(env, dict):
        env.update({k: v for k, v in RECORDED_BEFORE.items() if k.startswith("blacklist_")})
    return {**rec, "env_config": env, "format": TEAM_RECORD_FORMAT}


def _check_record(
    folder: RunFolder, record: dict, policies: list[str], robots: list[int], trials: int
) -> None:
    """Check a resuming run's ``record`` against the folder's ``team_run.json`` (an error naming every
    differing setting), then write the merged record atomically."""
    path = folder.file(TEAM_RUN_JSON)
    if path.exists():
        old = read_team_record(path)
        diff = record_differences(old, record, ("seed", "env_config", "team_config"))
        shared = set(old.get("policies", [])) & set(policies)  # a new policy may bring its options
        old_kw, new_kw = old.get("policy_kwargs", {}), record["policy_kwargs"]
        diff += record_differences(
            {"policy_kwargs": {p: old_kw.get(p, {}) for p in shared}},
            {"policy_kwargs": {p: new_kw.get(p, {}) for p in shared}},
            ["policy_kwargs"],
        )
        if diff:
            raise EvaluationError(
                f"{path.parent} holds team results with other settings ({'; '.join(diff)}); resume with "
                "the same settings or use another --out folder"
            )
        for name, spec in record["maps"].items():
            if name in old.get("maps", {}) and old["maps"][name] != spec:
                raise EvaluationError(
                    f"{path.parent}: map {name!r} was recorded from another file; use another --out"
                )
        kwargs = {**old.get("policy_kwargs", {}), **record["policy_kwargs"]}
        record = {**old, "maps": {**old.get("maps", {}), **record["maps"]}, "policy_kwargs": kwargs}
        policies = sorted(set(old.get("policies", [])) | set(policies))
        robots = sorted(set(old.get("robots", [])) | set(robots))
        trials = max(int(old.get("trials", 0)), trials)
    record.update(policies=policies, robots=robots, trials=trials, git_revision=git_commit())
    folder.write_record(TEAM_RUN_JSON, record)


def mean_se(values: list[float]) -> tuple[float | None, float | None]:
    """The mean of ``values`` and its standard error (None when there are fewer than 2; both None when
    there are none)."""
    if not values:
        return None, None
    a = np.asarray(values, dtype=np.float64)
    se = float(a.std(ddof=1) / math.sqrt(len(a))) if len(a) > 1 else None
    return float(a.mean()), se


def team_summary(
    rows: list[dict[str, str]], reference: str = "stour", oracle: list[dict[str, str]] | None = None
) -> list[dict[str, Any]]:
    """One summary row per (policy, robots): episodes, successes, contacts, mean makespan, and the paired
    ``speedup`` (vs the policy's one robot) and ``vs_ref`` (vs ``reference``'s one robot), mean and
    standard error over the (map, trial) pairs where both episodes reached the goal; with ``oracle``
    (the rows of ``team_oracle.csv``), ``vs_oracle``: makespan / the team oracle's for the same starts."""
    bound = {(o["map"], int(o["robots"]), int(o["trial"])): float(o["makespan_m"]) for o in oracle or []}

    def makespan(r: dict[str, str]) -> float | None:
        return float(r["makespan_m"]) if r["success"] == "1" and r["makespan_m"] else None

    single = {(r["map"], r["policy"], int(r["trial"])): makespan(r) for r in rows if int(r["robots"]) == 1}
    groups: dict[tuple[str, int], list[dict[str, str]]] = {}
    for r in rows:
        groups.setdefault((r["policy"], int(r["robots"])), []).append(r)
    out = []
    for (policy, k), rs in sorted(groups.items()):
        spans = [makespan(r) for r in rs]
        speed, vs_ref, vs_oracle = [], [], []
        for r, m in zip(rs, spans, strict=True):
            if m is None or m <= 0:
                continue
            b = bound.get((r["map"], k, int(r["trial"])))
            if b:
                vs_oracle.append(m / b)
            own = single.get((r["map"], policy, int(r["trial"])))
            ref = single.get((r["map"], reference, int(r["trial"])))
            if own:
                speed.append(own / m)
            if ref:
                vs_ref.append(m / ref)
        ok = [m for m in spans if m is not None]
        s_mean, s_se = mean_se(speed)
        v_mean, v_se = mean_se(vs_ref)
        o_mean, o_se = mean_se(vs_oracle)
        dm = [float(r["decision_ms_mean"]) for r in rs if r["decision_ms_mean"]]
        out.append(
            {
                "policy": policy,
                "robots": k,
                "episodes": len(rs),
                "successes": len(ok),
                "contacts": sum(int(r["contacts"] or 0) for r in rs),
                "makespan_m": float(np.mean(ok)) if ok else None,
                "speedup": s_mean,
                "speedup_se": s_se,
                "vs_ref": v_mean,
                "vs_ref_se": v_se,
                "pairs_ref": len(vs_ref),
                "vs_oracle": o_mean,
                "vs_oracle_se": o_se,
                "decision_ms_mean": float(np.mean(dm)) if dm else None,
            }
        )
    return out


def write_team_summary(out: Path, reference: str = "stour") -> list[dict[str, Any]]:
    """``team_summary.csv`` and ``team_summary.md`` of a team evaluation folder."""
    rows = read_team_episodes(Path(out) / TEAM_EPISODES_CSV)
    oracle_csv = Path(out) / "team_oracle.csv"
    oracle = (
        list(csv.DictReader(oracle_csv.read_text(encoding="utf-8").splitlines()))
        if oracle_csv.exists()
        else None
    )
    summary = team_summary(rows, reference, oracle)
    if not summary:
        raise MapError(f"{out}: no team episode recorded")
    head = list(summary[0])
    with open(Path(out) / TEAM_SUMMARY_CSV, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(head)
        for s in summary:
            w.writerow([csv_cell(s[c]) for c in head])

    def num(v: Any, se: Any = None) -> str:
        if v is None:
            return "-"
        return f"{v:.3f}" + ("" if se is None else f" ± {se:.3f}")

    table = [
        [
            s["policy"],
            str(s["robots"]),
            f"{s['successes']}/{s['episodes']}",
            str(s["contacts"]),
            num(s["makespan_m"]),
            num(s["speedup"], s["speedup_se"]),
            num(s["vs_ref"], s["vs_ref_se"]),
            num(s["vs_oracle"], s["vs_oracle_se"]),
            num(s["decision_ms_mean"]),
        ]
        for s in summary
    ]
    head_md = [
        "policy",
        "robots",
        "goal",
        "contacts",
        "makespan m",
        "speed-up vs 1 robot",
        f"makespan / {reference} (1 robot)",
        "makespan / team oracle",
        "decision ms",
    ]
    (Path(out) / TEAM_SUMMARY_MD).write_text(markdown_table(head_md, table), encoding="utf-8")
    return summary


def takes_checkpoint(name: str) -> bool:
    """Whether the team or single-robot policy ``name`` takes a ``checkpoint`` (its weights)."""
    factory = team_policy_factory(name) or policy_factory(name)
    return factory is not None and "checkpoint" in inspect.signature(factory).parameters


def team_checkpoint_kwargs(policies: list[str], values: Sequence[str]) -> dict[str, dict]:
    """``--checkpoint PATH`` (the one policy among ``policies`` that takes weights) or ``--checkpoint
    POLICY=PATH`` items as ``checkpoint`` keyword arguments per policy."""
    out: dict[str, dict] = {}
    takers = [p for p in policies if takes_checkpoint(p)]
    for v in values:
        name, sep, path = v.partition("=")
        if sep and name in policies:
            if name not in takers:
                raise ConfigError(f"--checkpoint {v}: policy {name!r} takes no checkpoint")
            targets = [name]
        elif len(takers) == 1:
            targets, path = takers, v
        elif not takers:
            raise ConfigError(f"--checkpoint {v}: none of {','.join(policies)} takes a checkpoint")
        else:
            raise ConfigError(
                f"--checkpoint {v}: {', '.join(takers)} each take a checkpoint; name the policy, e.g. "
                f"--checkpoint {takers[0]}={v}"
            )
        if not path.strip() or targets[0] in out:
            raise ConfigError(f"--checkpoint {v!r}: an empty path, or a second checkpoint for {targets[0]}")
        out[targets[0]] = {"checkpoint": path}
    return out


def team_option_kwargs(
    policies: list[str], values: list[str], checkpoints: Sequence[str] | None = None
) -> dict[str, dict]:
    """``--option POLICY.NAME=VALUE`` items (values as the single-robot ``--option`` reads them,
    :func:`frontier4d.overrides.option_value`) as keyword arguments per policy, with the ``--checkpoint``
    items (:func:`team_checkpoint_kwargs`); the policies check the names when they are made."""
    out: dict[str, dict] = team_checkpoint_kwargs(policies, checkpoints or [])
    for v in values:
        key, sep, raw = v.partition("=")
        policy, dot, name = key.strip().partition(".")
        if not (sep and dot and policy and name):
            raise ConfigError(f"--option {v!r}: expected POLICY.NAME=VALUE, e.g. team_tour.k=8")
        if policy not in policies:
            raise ConfigError(f"--option {v}: policy {policy!r} is not among --policies {','.join(policies)}")
        out.setdefault(policy, {})[name] = option_value(raw)
    return out


def cli_team_config(args: Any) -> TeamConfig:
    """The :class:`TeamConfig` of a command's ``--comm-range-m`` (None: one shared map)."""
    c = getattr(args, "comm_range_m", None)
    if c is not None and not (math.isfinite(c) and c > 0):
        raise ConfigError(f"--comm-range-m must be a number of metres > 0, got {c}")
    return TeamConfig(comm_range_m=c).validate()


def run_team_command(args: Any, policies: list[str], env_config: EnvConfig) -> int:
    """``frontier4d evaluate --robots K[,K...]``: the team evaluation of the command's maps, policies,
    trials (default 3), seed, workers, ``--option`` items, ``--comm-range-m`` and folder; prints the
    summary table."""
    for flag, given in (
        ("--starts", args.starts),
        ("--ray", args.ray),
        ("--trace-trials", args.trace_trials),
        ("--policy-module", args.policy_module),
    ):
        if given:
            raise ConfigError(f"{flag} is not available with --robots (team evaluation)")
    t0 = time.perf_counter()
    out = evaluate_team(
        args.maps,
        policies,
        args.robots,
        3 if args.trials is None else args.trials,
        args.seed,
        out_dir=args.out,
        env_config=env_config,
        team=cli_team_config(args),
        policy_kwargs=team_option_kwargs(policies, args.options, args.checkpoint),
        workers=args.workers,
        progress=not args.no_progress,
    )
    print((out / TEAM_SUMMARY_MD).read_text(encoding="utf-8"), end="")
    print(f"evaluate --robots: done in {time.perf_counter() - t0:.1f} s -> {out}", flush=True)
    return 0
