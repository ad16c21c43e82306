"""The evaluation harness: every policy on the same seeded starts of every map (paper Sec. V-B).

:func:`evaluate` builds the job list (map x trial x policy), draws each trial's start pose from
:mod:`frontier4d.eval.seeding` (so it depends only on the run seed, the map and the trial), runs the
episodes in worker processes (``spawn`` context; each worker builds one environment, one policy object
per policy name, and receives each map once, loaded by the parent), or on Ray actors
(``ray_address``, :mod:`frontier4d.eval.ray_pool`), and streams one row per finished episode to
``out_dir/episodes.csv`` (see :mod:`frontier4d.eval.records`). Re-running with the same ``out_dir``
skips the episodes already recorded; the run's seed and environment configuration are kept in
``out_dir/run.json`` and a rerun with different ones is refused (:class:`EvaluationError`), while new
maps, policies or more trials may be added to an existing run.

An episode ends when the environment terminates (95% explored, or no reachable frontier left), when it
truncates, or after ``env_config.max_decisions`` decisions; every ending is recorded (``success`` is
whether the explored-ratio goal was reached). An exception inside one episode is recorded as a failure
with its ``error`` message and the evaluation goes on.

Policies that act in another environment (the ``cnn`` baseline issues movement commands in
``frontier4d/LocalExplore-v0``) say so with an ``env_id`` attribute; the worker then builds that env
with ``Backend.make_named_env(env_id, env_config)`` (same simulator settings, start poses, noise seeds
and explored-ratio goal) and steps it like the frontier env. Such an env may set its own step guard
with a ``max_steps`` attribute (commands, instead of ``env_config.max_decisions`` decisions).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import json
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import threading
import time
import traceback
import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from frontier4d import interrupt
from frontier4d.config import MAX_TRIALS, EnvConfig, check_int, to_dict
from frontier4d.env import path_at_goal_or_none
from frontier4d.errors import ConfigError, MapError
from frontier4d.eval.records import (
    EPISODES_CSV,
    RUN_JSON,
    EpisodeWriter,
    EvaluationError,
    episode_key,
    output_folder,
    read_episodes,
    read_run_record,
    save_map_grid,
    save_trace,
    trace_path,
)
from frontier4d.eval.seeding import trial_seeds
from frontier4d.eval.starts import check_starts, starts_record, trials_and_starts

# --------------------------------------------------------------------------------------------- backend


def _real_make_env(env_config: EnvConfig) -> Any:
    from frontier4d.env import ExploreEnv

    return ExploreEnv(config=env_config)


def _real_make_named_env(env_id: str, env_config: EnvConfig) -> Any:
    from frontier4d.env.local import make_env_from_id

    return make_env_from_id(env_id, env_config)


def _real_load_map(spec: str, meter2pixel: int) -> Any:
    from frontier4d.maps import load_map

    return load_map(spec, meter2pixel=meter2pixel)


def _real_resolve_specs(specs: list[str]) -> list[str]:
    from frontier4d.maps import resolve_map_specs

    return resolve_map_specs(specs)


def _real_sample_start(occ_map: Any, sim_config: Any, rng: Any) -> tuple[float, float, float]:
    from frontier4d.env import sample_start_pose

    return sample_start_pose(occ_map, sim_config, rng)


def _real_make_policy(name: str, kwargs: dict) -> Any:
    from frontier4d.agents import make_policy

    return make_policy(name, **kwargs)


@dataclass(frozen=True)
class Backend:
    """Where the harness gets its environment, maps, start poses and policies.

    The default is the real :mod:`frontier4d.env`, :mod:`frontier4d.maps` and :mod:`frontier4d.agents`;
    tests substitute small fakes. Every field must be a module-level callable (it is pickled by reference
    into the ``spawn``-ed workers).
    """

    make_env: Callable[[EnvConfig], Any] = _real_make_env
    load_map: Callable[[str, int], Any] = _real_load_map
    resolve_specs: Callable[[list[str]], list[str]] = _real_resolve_specs
    sample_start: Callable[[Any, Any, Any], tuple[float, float, float]] = _real_sample_start
    make_policy: Callable[[str, dict], Any] = _real_make_policy
    make_named_env: Callable[[str, EnvConfig], Any] = _real_make_named_env
    """The env of a policy with an ``env_id`` attribute (e.g. ``cnn``: ``frontier4d/LocalExplore-v0``)."""


# ------------------------------------------------------------------------------------------------ jobs


@dataclass(frozen=True)
class Job:
    """One episode: ``policy`` from trial ``trial``'s start on map ``map_name``."""

    map_name: str
    map_key: str
    policy: str
    trial: int
    seed: int
    start_pose: tuple[float, float, float]
    env_seed: int
    policy_seed: int
    save_trace: bool


@dataclass
class _MapEntry:
    key: str  # spec string (or "<object:name>" for an OccupancyMap passed in directly)
    name: str
    occ_map: Any
    spec: str | None


def _policy_list(policies: str | Sequence[str]) -> list[str]:
    if isinstance(policies, str):
        policies = policies.split(",")
    out: list[str] = []
    for p in policies:
        p = str(p).strip()
        if not p:
            continue
        if p not in out:
            out.append(p)
    if not out:
        raise ConfigError("no policy given (e.g. --policies greedy,cost,random)")
    return out


def _load_maps(maps: Iterable[Any], env_config: EnvConfig, backend: Backend) -> list[_MapEntry]:
    items = list(maps) if not isinstance(maps, (str, Path)) else [maps]
    if not items:
        raise MapError("no map given (e.g. --maps generated:0)")
    objects = [m for m in items if not isinstance(m, (str, Path))]
    specs = [str(m) for m in items if isinstance(m, (str, Path))]
    entries: list[_MapEntry] = []
    for spec in backend.resolve_specs(specs) if specs else []:
        occ = backend.load_map(spec, env_config.sim.meter2pixel)
        entries.append(_MapEntry(key=spec, name=occ.name or Path(spec).stem, occ_map=occ, spec=spec))
    for occ in objects:
        if not hasattr(occ, "grid"):
            raise MapError(f"not a map specification or OccupancyMap: {occ!r}")
        name = occ.name or "map"
        entries.append(_MapEntry(key=f"<object:{name}>", name=name, occ_map=occ, spec=None))
    if not entries:  # e.g. a list file of comments only
        raise MapError(f"no map in {', '.join(specs)}")
    seen: dict[str, str] = {}
    for e in entries:
        if e.name in seen:
            raise MapError(
                f"two maps share the name {e.name!r} ({seen[e.name]} and {e.key}); map names key the results"
            )
        seen[e.name] = e.key
    return entries


def _normalise_policy_kwargs(
    policies: list[str], policy_kwargs: Mapping[str, Mapping] | None
) -> dict[str, dict]:
    policy_kwargs = dict(policy_kwargs or {})
    unknown = [k for k in policy_kwargs if k not in policies]
    if unknown:
        raise ConfigError(f"policy_kwargs for policies not evaluated: {', '.join(unknown)}")
    out = {}
    for p in policies:
        kw = policy_kwargs.get(p) or {}
        if not isinstance(kw, Mapping):
            raise ConfigError(f"policy_kwargs[{p!r}] must be a mapping of keyword arguments, got {kw!r}")
        out[p] = {k: (str(v) if isinstance(v, Path) else v) for k, v in kw.items()}
    return out


def build_jobs(
    entries: list[_MapEntry],
    policies: list[str],
    trials: int,
    seed: int,
    env_config: EnvConfig,
    backend: Backend,
    trace_trials: int | None = None,
    given_starts: Mapping[str, Sequence[tuple[float, float, float]]] | None = None,
) -> list[Job]:
    """All episodes of a run, trial-major (trial 0 of every map and policy first), so a run cut short
    still compares every policy on the same starts. ``given_starts``: the start poses per map name
    (:mod:`frontier4d.eval.starts`) instead of the seeded draws; a map has as many trials as poses."""
    starts: dict[tuple[str, int], tuple] = {}
    jobs = []
    for t in range(trials):
        for e in entries:
            if given_starts is not None and t >= len(given_starts[e.name]):
                continue
            ts = trial_seeds(seed, e.name, t)
            if (e.name, t) not in starts:
                if given_starts is not None:
                    pose = given_starts[e.name][t]
                else:
                    pose = backend.sample_start(e.occ_map, env_config.sim, ts.start_rng())
                starts[(e.name, t)] = tuple(float(v) for v in pose)
            for p in policies:
                jobs.append(
                    Job(
                        map_name=e.name,
                        map_key=e.key,
                        policy=p,
                        trial=t,
                        seed=seed,
                        start_pose=starts[(e.name, t)],  # type: ignore[arg-type]
                        env_seed=ts.env_seed,
                        policy_seed=ts.policy_seed,
                        save_trace=trace_trials is None or t < trace_trials,
                    )
                )
    return jobs


# ---------------------------------------------------------------------------------------------- worker


@dataclass
class _Worker:
    """The per-process state: one env, one policy object per name, a cache of loaded maps."""

    backend: Backend
    env_config: EnvConfig
    policy_kwargs: dict[str, dict]
    out_dir: Path
    map_specs: dict[str, str | None]
    maps: dict[str, Any] = field(default_factory=dict)
    env: Any = None
    named_envs: dict[str, Any] = field(default_factory=dict)
    policies: dict[str, Any] = field(default_factory=dict)
    policy_modules: tuple[str, ...] = ()
    """Modules registering more policies (:func:`frontier4d.agents.base.import_policy_module`), imported
    in the worker before its first policy is made."""

    def _map(self, key: str) -> Any:
        if key not in self.maps:
            spec = self.map_specs[key]
            if spec is None:
                raise MapError(f"map {key} is not available in this worker")
            self.maps[key] = self.backend.load_map(spec, self.env_config.sim.meter2pixel)
        return self.maps[key]

    def _policy(self, name: str) -> Any:
        if name not in self.policies:
            if self.policy_modules:
                from frontier4d.agents.base import import_policy_module

                for m in self.policy_modules:
                    import_policy_module(m)
            self.policies[name] = self.backend.make_policy(name, self.policy_kwargs.get(name, {}))
        return self.policies[name]

    def _env_for(self, policy: Any) -> Any:
        """The frontier env, or the env named by the policy's ``env_id`` attribute (built once)."""
        env_id = getattr(policy, "env_id", None)
        if env_id is None:
            if self.env is None:
                self.env = self.backend.make_env(self.env_config)
            return self.env
        if env_id not in self.named_envs:
            self.named_envs[env_id] = self.backend.make_named_env(env_id, self.env_config)
        return self.named_envs[env_id]

    def run(self, job: Job, keep_trace: bool = False) -> Any:
        """The episode's row; the trace (when ``job.save_trace``) goes into ``out_dir``, or, with
        ``keep_trace`` (a worker on another machine), is returned: ``(row, trace or None)``."""
        t0 = time.perf_counter()
        row = _blank_row(job)
        kept = None
        try:
            policy = self._policy(job.policy)
            result, trace = run_episode(
                self._env_for(policy), policy, self._map(job.map_key), job, self.env_config
            )
            row.update(result)
            if job.save_trace and keep_trace:
                kept = trace
            elif job.save_trace:
                save_trace(trace_path(self.out_dir, job.map_name, job.policy, job.trial), **trace)
        except Exception as exc:  # one failing episode is a recorded failure, never a crash
            interrupt.check()  # ... unless it is a Ctrl-C in disguise: then the run stops, unrecorded
            row.update(success=False, termination="error", error=_error_text(exc))
            self.env = None  # the env may be in a broken state: rebuild it for the next episode
            self.named_envs.clear()
            self.policies.pop(job.policy, None)
        row["wall_s"] = round(time.perf_counter() - t0, 4)
        return (row, kept) if keep_trace else row


def _error_text(exc: BaseException) -> str:
    where = traceback.extract_tb(exc.__traceback__)
    loc = f" [{Path(where[-1].filename).name}:{where[-1].lineno}]" if where else ""
    return f"{type(exc).__name__}: {exc}"[:400] + loc


def _blank_row(job: Job) -> dict[str, Any]:
    x, y, th = job.start_pose
    return {
        "map": job.map_name,
        "policy": job.policy,
        "trial": job.trial,
        "seed": job.seed,
        "start_x_m": x,
        "start_y_m": y,
        "start_theta_rad": th,
        "success": False,
        "path_length_m": None,
        "explored_ratio": None,
        "decisions": None,
        "steps": None,
        "collisions": None,
        "wall_s": None,
        "total_path_m": None,
        "env_seed": job.env_seed,
        "policy_seed": job.policy_seed,
        "termination": None,
        "error": None,
    }


def run_episode(env: Any, policy: Any, occ_map: Any, job: Job, env_config: EnvConfig) -> tuple[dict, dict]:
    """Run one episode of ``policy`` from ``job.start_pose``; return (row fields, trace arrays).

    The episode ends when the env terminates or truncates, or after ``env_config.max_decisions``
    decisions (the harness's own guard; an env with a ``max_steps`` attribute, such as LocalExplore-v0
    whose steps are movement commands, sets that guard instead). ``path_length_m`` is
    ``info["path_at_goal_m"]``, the path length when the explored-ratio goal was first reached (None when
    it never was: ``inf`` in the info of a frontier4d env).
    """
    obs, info = env.reset(seed=job.env_seed, options={"map": occ_map, "start_pose": job.start_pose})
    policy.reset(env, seed=job.policy_seed)
    goal = env_config.explored_ratio_goal
    terminated = truncated = bool(float(info.get("explored_ratio", 0.0)) >= goal)
    n = 0
    hit_limit = False
    limit = int(getattr(env, "max_steps", env_config.max_decisions))
    while not (terminated or truncated):
        if n >= limit:
            hit_limit = True
            break
        obs, _reward, terminated, truncated, info = env.step(policy.act(obs))
        n += 1
    explored = float(info.get("explored_ratio", 0.0))
    total_path = float(info.get("path_length_m", 0.0))
    if "path_at_goal_m" in info:  # inf (a frontier4d env) or None: not reached
        at_goal = path_at_goal_or_none(info)
    else:  # an env without the key: the goal counts when the final ratio reaches it
        at_goal = total_path if explored >= goal else None
    success = at_goal is not None
    if success:
        termination = "goal"
    elif hit_limit:
        termination = "decision_limit"
    elif truncated:
        termination = "truncated"
    else:
        termination = "no_frontier"
    fields = {
        "success": success,
        "path_length_m": None if at_goal is None else float(at_goal),
        "explored_ratio": explored,
        "decisions": int(info.get("decisions", n)),
        "steps": int(info.get("steps", 0)),
        "collisions": int(info.get("collisions", 0)),
        "total_path_m": total_path,
        "termination": termination,
    }
    keys = ("trajectory", "decision_points", "explored_curve")
    episode_trace = getattr(getattr(env, "unwrapped", env), "episode_trace", None)
    if episode_trace is not None:  # a frontier4d env (EpisodeTrace)
        arrays = episode_trace()
        trace = {key: getattr(arrays, key) for key in keys}
    else:  # another env: whatever arrays of these names its last info holds
        trace = {key: info.get(key) for key in keys}
    trace["start_pose"] = job.start_pose
    return fields, trace


_WORKER: _Worker | None = None


def _init_worker(worker: _Worker, parent_pid: int) -> None:
    global _WORKER
    init_pool_worker(parent_pid)
    _WORKER = worker


def init_pool_worker(parent_pid: int) -> None:
    """Start a pool worker of the evaluation or the oracle: it ignores Ctrl-C (the parent's to handle:
    it terminates the workers, so a worker never records a row cut short), runs one BLAS/torch thread
    (the workers are the parallelism) and exits once its parent ``parent_pid`` is gone."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    # a parent killed outright (SIGTERM/SIGKILL) cannot terminate its workers, and a worker of a dead
    # parent would wait for work forever: each watches its parent and exits
    threading.Thread(target=_exit_when_orphaned, args=(parent_pid,), daemon=True).start()


def _exit_when_orphaned(parent_pid: int, poll_s: float = 1.0) -> None:
    # the parent's pid comes from the parent: one killed before this thread starts is noticed too
    while os.getppid() == parent_pid:
        time.sleep(poll_s)
    os._exit(1)


def _run_job(job: Job) -> dict[str, Any]:
    assert _WORKER is not None, "worker not initialised"
    return _WORKER.run(job)


# -------------------------------------------------------------------------------------------- run.json


def _git_revision() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    return out.stdout.strip() or None


def _jsonable(x: Any) -> Any:
    return json.loads(json.dumps(x, default=str))


def _check_run_json(
    out_dir: Path,
    seed: int,
    env_config: EnvConfig,
    entries: list[_MapEntry],
    policies: list[str],
    trials: int,
    policy_kwargs: dict[str, dict],
    starts: Mapping[str, Sequence] | None = None,
) -> None:
    """Create ``run.json`` or check that this run is compatible with the one recorded there (a run
    from given ``starts`` records them; a resume must give the same)."""
    from frontier4d import __version__

    path = out_dir / RUN_JSON
    cfg = _jsonable(to_dict(env_config))
    maps = {e.name: _map_record(e) for e in entries}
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
        if old.get("env_config") != cfg:
            diff = _first_difference(old.get("env_config"), cfg)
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
        "git_revision": _git_revision(),
    }
    tmp = path.with_name(RUN_JSON + ".tmp")
    tmp.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def _map_record(e: _MapEntry) -> dict[str, Any]:
    """What ``run.json`` keeps of a map: where it came from and a fingerprint of its grid (a resumed run
    may name the same map differently, e.g. by HouseExpo id instead of path, but not change it)."""
    grid = np.ascontiguousarray(e.occ_map.grid, dtype=np.uint8)
    return {
        "spec": e.spec,
        "shape": list(grid.shape),
        "resolution_m": float(e.occ_map.resolution_m),
        "grid_crc32": zlib.crc32(repr((grid.shape, float(e.occ_map.resolution_m))).encode() + grid.tobytes()),
    }


def _first_difference(a: Any, b: Any, prefix: str = "") -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                return _first_difference(a.get(k), b.get(k), f"{prefix}{k}.")
    return f"{prefix.rstrip('.')}: {a!r} then, {b!r} now"


# -------------------------------------------------------------------------------------------- evaluate


def evaluate(
    maps: Iterable[Any],
    policies: str | Sequence[str],
    trials: int | None,
    seed: int,
    workers: int = 1,
    out_dir: str | Path = "eval_out",
    env_config: EnvConfig = EnvConfig(),  # noqa: B008  (frozen dataclass)
    policy_kwargs: Mapping[str, Mapping] | None = None,
    progress: bool = True,
    *,
    trace_trials: int | None = None,
    backend: Backend | None = None,
    ray_address: str | None = None,
    policy_modules: Sequence[str] = (),
    starts: str | Path | Mapping[str, Sequence] | None = None,
) -> Path:
    """Run every policy ``trials`` times on every map from the same seeded starts; stream the results.

    Args:
        maps: map specifications (files, folders, ``generated:SEED``, id-list files; anything
            :func:`frontier4d.maps.resolve_map_specs` takes) and/or ``OccupancyMap`` objects.
        policies: policy names (``["greedy", "cost"]`` or ``"greedy,cost"``), see
            :func:`frontier4d.agents.available_policies`.
        trials: episodes per map and policy (paper: 100), >= 1; None with ``starts``.
        seed: run seed (>= 0); trial ``t`` on map ``m`` starts from a pose that depends only on
            ``(seed, m, t)`` (see :mod:`frontier4d.eval.seeding`).
        workers: worker processes (>= 1); 1 runs in this process.
        out_dir: result folder (created); an existing one from the same seed is resumed.
        env_config: environment settings (``max_decisions`` bounds every episode).
        policy_kwargs: keyword arguments per policy name, e.g. ``{"dgcnn": {"checkpoint": "q.safetensors"}}``.
        progress: show a tqdm progress bar on stderr.
        trace_trials: keep traces (trajectory, decision points, explored curve) for trials below this
            number only; None keeps every trial's.
        backend: where env, maps and policies come from (tests use fakes).
        policy_modules: modules (names, or ``.py`` files) that register more policies with
            :func:`frontier4d.agents.register_policy`; imported here and in every worker (on Ray, each
            machine must be able to import them).
        ray_address: None runs ``workers`` local processes; otherwise the episodes run on ``workers``
            Ray actors (the optional ``ray`` extra; :mod:`frontier4d.eval.ray_pool`): ``"local"``
            starts Ray on this machine, ``"auto"`` / ``"HOST:PORT"`` / ``"ray://HOST:PORT"`` join a
            cluster. The rows are the same either way, ``wall_s`` aside.
        starts: start poses instead of the seeded draws: a starts CSV (:mod:`frontier4d.eval.starts`)
            or ``{map_name: [(x_m, y_m, theta_rad), ...]}``, for every map; trial ``t`` of a map starts
            from its ``t``-th pose (then ``trials`` must be None). Recorded in ``run.json``.

    Returns:
        ``out_dir`` as a Path; it holds ``episodes.csv``, ``run.json``, ``traces/`` and ``maps/``.
    """
    refuse_in_worker_bootstrap("evaluate()")
    backend = backend or Backend()
    trials, starts = trials_and_starts(trials, starts, MAX_TRIALS)
    workers = check_int("workers", workers, 1)
    seed = check_int("seed", seed, 0)
    if ray_address is not None:  # a missing extra or a bad address fails before any file is written
        from frontier4d.eval.ray_pool import checked_address

        ray_address = checked_address(ray_address)
    if trace_trials is not None:
        trace_trials = check_int("trace_trials", trace_trials, 0)
    if not isinstance(env_config, EnvConfig):
        raise ConfigError(f"env_config must be an EnvConfig, got {type(env_config).__name__}")
    env_config.validate()
    from frontier4d.agents.base import import_policy_module

    if isinstance(policy_modules, str):
        policy_modules = [policy_modules]
    modules = tuple(import_policy_module(m) for m in policy_modules)  # before the names are checked
    policy_list = _policy_list(policies)
    kwargs = _normalise_policy_kwargs(policy_list, policy_kwargs)
    for p in policy_list:  # unknown names / bad checkpoints / bad options fail here, before any episode
        try:
            backend.make_policy(p, kwargs[p])
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"policy {p!r} with {kwargs[p]}: {exc}") from None
    entries = _load_maps(maps, env_config, backend)
    if starts is not None:
        starts = check_starts(starts, {e.name: e.occ_map for e in entries}, env_config.sim, MAX_TRIALS)

    from frontier4d.eval import ray_pool

    # on Ray, connect before the output folder is made: an unreachable cluster leaves no files
    with ray_pool.session(ray_address, workers):
        return _run_evaluation(
            out_dir,
            seed=seed,
            env_config=env_config,
            entries=entries,
            policy_list=policy_list,
            trials=trials,
            kwargs=kwargs,
            backend=backend,
            trace_trials=trace_trials,
            workers=workers,
            progress=progress,
            on_ray=ray_address is not None,
            policy_modules=modules,
            starts=starts,
        )


def _run_evaluation(
    out_dir: str | Path,
    *,
    seed: int,
    env_config: EnvConfig,
    entries: list[_MapEntry],
    policy_list: list[str],
    trials: int,
    kwargs: dict[str, dict],
    backend: Backend,
    trace_trials: int | None,
    workers: int,
    progress: bool,
    on_ray: bool,
    policy_modules: tuple[str, ...] = (),
    starts: Mapping[str, Sequence] | None = None,
) -> Path:
    """:func:`evaluate` once its arguments are checked and its maps loaded (inside a Ray session when
    ``on_ray``)."""
    out = output_folder(out_dir, "evaluation folder")
    _check_run_json(out, seed, env_config, entries, policy_list, trials, kwargs, starts)
    for e in entries:
        save_map_grid(out, e.name, e.occ_map.grid, e.occ_map.resolution_m)

    done = {episode_key(r) for r in read_episodes(out / EPISODES_CSV, repair=True)}
    jobs = [
        j
        for j in build_jobs(entries, policy_list, trials, seed, env_config, backend, trace_trials, starts)
        if (j.map_name, j.policy, j.trial) not in done
    ]
    worker = _Worker(
        backend=backend,
        env_config=env_config,
        policy_kwargs=kwargs,
        out_dir=out,
        map_specs={e.key: e.spec for e in entries},
        policy_modules=policy_modules,
    )
    if not jobs:
        return out

    from tqdm import tqdm

    bar = tqdm(
        total=len(jobs),
        file=sys.stderr,
        disable=not progress,
        desc="evaluate",
        unit="episode",
        dynamic_ncols=True,
    )
    n_fail = 0
    try:
        with interrupt.installed(), EpisodeWriter(out / EPISODES_CSV) as writer:

            def record(row: dict[str, Any]) -> None:
                nonlocal n_fail
                writer.write(row)
                n_fail += not row["success"]
                bar.update(1)
                bar.set_postfix(failures=n_fail, refresh=False)
                interrupt.check()  # a Ctrl-C swallowed during the episode stops the run here

            # the maps loaded here go to every worker (pickled once per process): no reloading, and
            # every worker is certain to explore exactly the map the start poses were drawn on
            worker.maps.update({e.key: e.occ_map for e in entries})
            n_proc = min(workers, len(jobs))
            if on_ray:
                from frontier4d.eval.ray_pool import run_on_ray

                def record_with_trace(row: dict[str, Any], trace: dict[str, Any] | None) -> None:
                    if trace is not None:  # before its row: a recorded episode always has its trace
                        save_trace(trace_path(out, row["map"], row["policy"], int(row["trial"])), **trace)
                    record(row)

                run_on_ray(worker, jobs, n_proc, record_with_trace)
            elif n_proc == 1:
                with _one_torch_thread():  # as in a worker process: the same speed at any --workers
                    for job in jobs:
                        record(worker.run(job))
            else:
                run_pool(_run_job, jobs, n_proc, record, _init_worker, (worker, os.getpid()))
    finally:
        bar.close()
    return out


@contextlib.contextmanager
def _one_torch_thread():
    """Limit torch to one intra-op thread while episodes run in this process (restored after): a
    learned policy's batch-1 forward gains nothing from more threads, and on a loaded machine extra
    threads slow it down several-fold."""
    torch = sys.modules.get("torch")
    if torch is None:
        yield
        return
    prev = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(prev)


def refuse_in_worker_bootstrap(what: str) -> None:
    """EvaluationError when ``what`` runs while a spawned worker process imports the main script.

    Worker processes are spawned: each one imports the ``__main__`` module. A script that calls
    ``evaluate(workers=2)`` at its top level, without ``if __name__ == "__main__":``, would have every
    worker run the whole evaluation again (multiprocessing stops it with a RuntimeError about the
    bootstrapping phase, and the parent only sees its workers die); this says what to change instead.
    """
    if getattr(mp.current_process(), "_inheriting", False):
        raise EvaluationError(
            f"{what} was called while a worker process was importing your script: worker processes "
            'import the main module, so put the call under `if __name__ == "__main__":`'
        )


def run_pool(
    fn: Callable[[Any], dict[str, Any]],
    items: Iterable[Any],
    n_proc: int,
    record: Callable[[dict], None],
    initializer: Callable[..., None],
    initargs: tuple,
) -> None:
    """``record(fn(item))`` for every item, on ``n_proc`` spawned worker processes, in the order the
    items finish. The initializer must make the workers ignore SIGINT (:func:`init_pool_worker` does).
    On any exception here (Ctrl-C, a dead worker, a full disk) the workers are terminated at once and
    the exception goes on: what ``record`` saved is kept, nothing else runs."""
    ctx = mp.get_context("spawn")
    pool = cf.ProcessPoolExecutor(
        max_workers=n_proc, mp_context=ctx, initializer=initializer, initargs=initargs
    )
    pending: set[cf.Future] = set()
    it = iter(items)
    try:
        while True:
            while len(pending) < 2 * n_proc:  # a short queue: an interrupt leaves little work in flight
                item = next(it, None)
                if item is None:
                    break
                pending.add(pool.submit(fn, item))
            if not pending:
                break
            finished, pending = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for fut in finished:
                try:
                    record(fut.result())
                except cf.process.BrokenProcessPool:
                    raise EvaluationError(
                        "a worker process died (out of memory, or see its error above); the rows "
                        "finished so far are saved, run the same command again to resume"
                    ) from None
    except BaseException:  # stop the workers now, keep what is saved
        procs = list(getattr(pool, "_processes", {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.terminate()
        for p in procs:
            p.join(timeout=5)
        raise
    pool.shutdown(wait=True)


__all__ = ["Backend", "EvaluationError", "Job", "build_jobs", "evaluate", "run_episode"]
