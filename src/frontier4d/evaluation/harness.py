"""The evaluation harness: every policy on the same seeded starts of every map (paper Sec. V-B).

:func:`evaluate` builds the job list (map x trial x policy), draws each trial's start pose from
:mod:`frontier4d.evaluation.seeding` (so it depends only on the run seed, the map and the trial), runs the
episodes in worker processes (``spawn`` context; each worker builds one environment, one policy object
per policy name, and receives each map once, loaded by the parent), or on Ray actors
(``ray_address``, :mod:`frontier4d.evaluation.ray_pool`), and streams one row per finished episode to
``out_dir/episodes.csv`` (see :mod:`frontier4d.evaluation.records`). Re-running with the same ``out_dir``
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

import os
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from frontier4d import interrupt
from frontier4d.config import MAX_TRIALS, EnvConfig, check_int
from frontier4d.errors import ConfigError
from frontier4d.evaluation import ray_pool
from frontier4d.evaluation.jobs import (
    Backend,
    MapEntry,
    build_jobs,
    load_maps,
    normalise_policy_kwargs,
    policy_names,
)
from frontier4d.evaluation.ray_pool import checked_address, run_on_ray
from frontier4d.evaluation.records import (
    EPISODES_CSV,
    EpisodeWriter,
    episode_key,
    output_folder,
    read_episodes,
    save_map_grid,
    save_trace,
    trace_path,
)
from frontier4d.evaluation.run_record import check_run_json
from frontier4d.evaluation.starts import check_starts, trials_and_starts
from frontier4d.evaluation.workers import (
    Worker,
    init_worker,
    one_torch_thread,
    refuse_in_worker_bootstrap,
    run_job,
    run_pool,
)
from frontier4d.policies.registry import import_policy_module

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
            :func:`frontier4d.policies.available_policies`.
        trials: episodes per map and policy (paper: 100), >= 1; None with ``starts``.
        seed: run seed (>= 0); trial ``t`` on map ``m`` starts from a pose that depends only on
            ``(seed, m, t)`` (see :mod:`frontier4d.evaluation.seeding`).
        workers: worker processes (>= 1); 1 runs in this process.
        out_dir: result folder (created); an existing one from the same seed is resumed.
        env_config: environment settings (``max_decisions`` bounds every episode).
        policy_kwargs: keyword arguments per policy name, e.g. ``{"dgcnn": {"checkpoint": "q.safetensors"}}``.
        progress: show a tqdm progress bar on stderr.
        trace_trials: keep traces (trajectory, decision points, explored curve) for trials below this
            number only; None keeps every trial's.
        backend: where env, maps and policies come from (tests use fakes).
        policy_modules: modules (names, or ``.py`` files) that register more policies with
            :func:`frontier4d.policies.register_policy`; imported here and in every worker (on Ray, each
            machine must be able to import them).
        ray_address: None runs ``workers`` local processes; otherwise the episodes run on ``workers``
            Ray actors (the optional ``ray`` extra; :mod:`frontier4d.evaluation.ray_pool`): ``"local"``
            starts Ray on this machine, ``"auto"`` / ``"HOST:PORT"`` / ``"ray://HOST:PORT"`` join a
            cluster. The rows are the same either way, ``wall_s`` aside.
        starts: start poses instead of the seeded draws: a starts CSV (:mod:`frontier4d.evaluation.starts`)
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
        ray_address = checked_address(ray_address)
    if trace_trials is not None:
        trace_trials = check_int("trace_trials", trace_trials, 0)
    if not isinstance(env_config, EnvConfig):
        raise ConfigError(f"env_config must be an EnvConfig, got {type(env_config).__name__}")
    env_config.validate()

    if isinstance(policy_modules, str):
        policy_modules = [policy_modules]
    modules = tuple(import_policy_module(m) for m in policy_modules)  # before the names are checked
    policy_list = policy_names(policies)
    kwargs = normalise_policy_kwargs(policy_list, policy_kwargs)
    for p in policy_list:  # unknown names / bad checkpoints / bad options fail here, before any episode
        try:
            backend.make_policy(p, kwargs[p])
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"policy {p!r} with {kwargs[p]}: {exc}") from None
    entries = load_maps(maps, env_config, backend)
    if starts is not None:
        starts = check_starts(starts, {e.name: e.occ_map for e in entries}, env_config.sim, MAX_TRIALS)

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
    entries: list[MapEntry],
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
    check_run_json(out, seed, env_config, entries, policy_list, trials, kwargs, starts)
    for e in entries:
        save_map_grid(out, e.name, e.occ_map.grid, e.occ_map.resolution_m)

    done = {episode_key(r) for r in read_episodes(out / EPISODES_CSV, repair=True)}
    jobs = [
        j
        for j in build_jobs(entries, policy_list, trials, seed, env_config, backend, trace_trials, starts)
        if (j.map_name, j.policy, j.trial) not in done
    ]
    worker = Worker(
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

                def record_with_trace(row: dict[str, Any], trace: dict[str, Any] | None) -> None:
                    if trace is not None:  # before its row: a recorded episode always has its trace
                        save_trace(trace_path(out, row["map"], row["policy"], int(row["trial"])), **trace)
                    record(row)

                run_on_ray(worker, jobs, n_proc, record_with_trace)
            elif n_proc == 1:
                with one_torch_thread():  # as in a worker process: the same speed at any --workers
                    for job in jobs:
                        record(worker.run(job))
            else:
                run_pool(run_job, jobs, n_proc, record, init_worker, (worker, os.getpid()))
    finally:
        bar.close()
    return out
