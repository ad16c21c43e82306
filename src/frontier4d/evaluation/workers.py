"""Running the evaluation's episodes: one episode (:func:`run_episode`), the per-process worker (one env,
one policy per name, maps received once) and the process pool (:func:`run_pool`, ``spawn`` context,
workers exit when orphaned)."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from frontier4d import interrupt
from frontier4d.config import EnvConfig
from frontier4d.env import path_at_goal_or_none
from frontier4d.errors import MapError
from frontier4d.evaluation.jobs import Backend, Job
from frontier4d.evaluation.records import (
    EvaluationError,
    save_trace,
    trace_path,
)
from frontier4d.policies.registry import import_policy_module

# ---------------------------------------------------------------------------------------------- worker


@dataclass
class Worker:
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
    """Modules registering more policies (:func:`frontier4d.policies.registry.import_policy_module`), imported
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


_WORKER: Worker | None = None


def init_worker(worker: Worker, parent_pid: int) -> None:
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


def run_job(job: Job) -> dict[str, Any]:
    assert _WORKER is not None, "worker not initialised"
    return _WORKER.run(job)


@contextlib.contextmanager
def one_torch_thread():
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
