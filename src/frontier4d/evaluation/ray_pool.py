"""Episodes on Ray actors: :func:`frontier4d.evaluation.evaluate` across the cores of several machines.

The optional extra (``pip install "frontier4d[ray]"``). ``evaluate(..., ray_address=ADDRESS)`` and
``frontier4d evaluate --ray ADDRESS`` run the same jobs as the local process pool, on ``workers`` Ray
actors of one CPU each:

* ``ADDRESS = "local"`` starts a private Ray instance on this machine with ``workers`` CPUs and stops
  it afterwards;
* ``"auto"``, ``"HOST:PORT"`` or ``"ray://HOST:PORT"`` join a running cluster (``ray start --head`` on
  one machine, ``ray start --address HOST:PORT`` on the others) and leave it running.

Each actor is one evaluation worker (:class:`frontier4d.evaluation.workers.Worker`: one env, one policy
object per name), built once from the parent's worker, maps included: the maps are loaded and checked
by the parent and shipped through Ray's object store, so the other machines need frontier4d, not the
map data. A ``--checkpoint PATH`` is read where the policy is built, so on a cluster it must exist at
that path on every machine. The actors return each episode's row and trace, and the parent writes both
into the output folder, so a run on a cluster streams into the same resumable ``episodes.csv``. A job's
start pose and seeds are fixed before it is sent: the rows are those of a local run, bit for bit, but
``wall_s`` and the row order.
"""

from __future__ import annotations

import contextlib
import os
import socket
import sys
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from frontier4d.errors import ConfigError
from frontier4d.evaluation.records import EvaluationError

LOCAL = "local"
"""The ``ray_address`` that starts (and stops) a Ray instance on this machine."""


def import_ray() -> Any:
    """The ``ray`` module, or a ConfigError naming the optional extra that provides it."""
    try:
        import ray
    except ImportError:
        raise ConfigError(
            'running on Ray needs the optional extra: pip install "frontier4d[ray]" (or pip install ray)'
        ) from None
    return ray


def check_address(address: Any) -> str:
    """``address`` as a non-empty string (``local``, ``auto``, ``HOST:PORT``, ``ray://HOST:PORT``)."""
    if not isinstance(address, str) or not address.strip():
        raise ConfigError(
            f"the Ray address must be local, auto, HOST:PORT or ray://HOST:PORT, got {address!r}"
        )
    return address.strip()


def _host_port(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of a ``HOST:PORT`` or ``ray://HOST:PORT`` address (None for ``local`` / ``auto``)."""
    rest = address[len("ray://") :] if address.startswith("ray://") else address
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit():
        return None
    return host.strip("[]"), int(port)


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Fail fast when nothing listens at an explicit address (Ray itself retries for minutes)."""
    hp = _host_port(address)
    if hp is None:
        return
    try:
        socket.create_connection(hp, timeout=timeout_s).close()
    except OSError as exc:
        raise EvaluationError(
            f"no Ray cluster answers at {address!r} ({exc.strerror or exc}); start one with "
            "`ray start --head`, or use --ray local"
        ) from None


class RaySession:
    """Start or join Ray for one run (a context manager): ``local`` starts a private instance with
    ``n_cpus`` CPUs and stops it on exit; another address joins that cluster and disconnects on exit;
    a Ray session the caller already opened is used as it is and left open."""

    def __init__(self, address: str, n_cpus: int) -> None:
        self.address = check_address(address)
        self.ray = import_ray()
        self.n_cpus = n_cpus
        self.opened = False

    def __enter__(self) -> RaySession:
        ray = self.ray
        if ray.is_initialized():
            return self
        if self.address != LOCAL and self.address != "auto":
            _check_reachable(self.address)
        # Ray's C++ core logs connection retries to stderr; keep errors only unless the user chose
        os.environ.setdefault("RAY_BACKEND_LOG_LEVEL", "error")
        try:
            if self.address == LOCAL:
                ray.init(
                    num_cpus=self.n_cpus,
                    include_dashboard=False,
                    log_to_driver=False,
                    configure_logging=False,
                )
            else:
                ray.init(address=self.address, log_to_driver=False, configure_logging=False)
        except Exception as exc:  # Ray raises ConnectionError, RuntimeError, ValueError, ... by version
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise EvaluationError(f"could not start or join Ray at {self.address!r}: {msg}") from None
        self.opened = True
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.opened:
            self.ray.shutdown()  # stops a "local" instance; from a cluster it only disconnects
            self.opened = False


def session(address: str | None, n_cpus: int) -> contextlib.AbstractContextManager:
    """A :class:`RaySession` for ``address``, or a context that does nothing when it is None (the run
    stays in local processes); entered before a run writes anything, so an unreachable cluster leaves
    no files."""
    return contextlib.nullcontext() if address is None else RaySession(address, n_cpus)


def checked_address(address: Any) -> str:
    """:func:`check_address`, then whether the ``ray`` module imports (:func:`import_ray`): what a run
    checks before it writes anything. A malformed address is refused first, with or without Ray."""
    checked = check_address(address)
    import_ray()
    return checked


class _Actor:
    """A Ray actor (one CPU) holding one copy of the caller's ``shared`` object (its own, mutable: an
    evaluation worker keeps its env and policies in it), calling ``fn(shared, job, *extra)``."""

    def __init__(self, shared: Any) -> None:
        # as in a process-pool worker: one BLAS / torch thread, the actors are the parallelism
        for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
            os.environ.setdefault(var, "1")
        if "torch" in sys.modules:
            sys.modules["torch"].set_num_threads(1)
        self.shared = shared

    def call(self, fn: Callable, job: Any, *extra: Any) -> Any:
        return fn(self.shared, job, *extra)


class ActorPool:
    """``n_actors`` actors (at most one per CPU of the cluster), each built once from ``shared`` (sent
    through the object store once), inside an open :class:`RaySession`. :meth:`stream` runs jobs on
    them; :meth:`close` (or leaving the ``with`` block) kills them."""

    def __init__(self, shared: Any, n_actors: int) -> None:
        self.ray = import_ray()
        # an actor the cluster has no CPU for would wait forever, and so would the jobs queued on it
        n_cpus = int(self.ray.cluster_resources().get("CPU", 1))
        self.n_actors = max(1, min(int(n_actors), n_cpus))
        ref = self.ray.put(shared)
        actor_cls = self.ray.remote(num_cpus=1)(_Actor)
        self.actors = [actor_cls.remote(ref) for _ in range(self.n_actors)]

    def __enter__(self) -> ActorPool:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        for actor in self.actors:
            self.ray.kill(actor)
        self.actors = []

    def stream(self, fn: Callable, jobs: Iterable, extra: tuple = ()) -> Iterator[tuple[int, Any]]:
        """``(index, fn(shared, job, *extra))`` for every job, as they finish. ``fn`` must be importable
        (a module-level function); ``extra`` are sent once (``ray.put``) and shared by every call. A
        short queue (two jobs per actor) keeps little work in flight, so an interrupt or a lost machine
        costs only the jobs running then. A failed call (a Ray error, or an exception ``fn`` raised)
        raises EvaluationError."""
        ray = self.ray
        extra_refs = [ray.put(x) for x in extra]
        it = iter(enumerate(jobs))
        pending: dict[Any, tuple[Any, int]] = {}  # object ref -> (actor, job index)

        def submit(actor: Any) -> None:
            nxt = next(it, None)
            if nxt is not None:
                pending[actor.call.remote(fn, nxt[1], *extra_refs)] = (actor, nxt[0])

        for actor in self.actors:
            submit(actor)
            submit(actor)
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            actor, index = pending.pop(done[0])
            try:
                result = ray.get(done[0])
            except ray.exceptions.RayError as exc:
                cause = getattr(exc, "cause", None) or exc
                first = (str(cause).strip().splitlines() or [type(cause).__name__])[-1][:300]
                raise EvaluationError(
                    f"a Ray worker failed ({type(exc).__name__}: {first}); the results finished so far "
                    "are saved, run the same command again to resume"
                ) from None
            yield index, result
            submit(actor)


def _run_episode(worker: Any, job: Any) -> tuple[dict[str, Any], dict[str, Any] | None]:
    return worker.run(job, keep_trace=True)


def run_on_ray(
    worker: Any,
    jobs: list,
    n_actors: int,
    record: Callable[[dict[str, Any], dict[str, Any] | None], None],
) -> None:
    """The evaluation's jobs on ``n_actors`` actors built from ``worker`` (an evaluation worker), inside
    an open :class:`RaySession`; ``record(row, trace)`` each result in the parent as it arrives."""
    with ActorPool(worker, n_actors) as pool:
        for _, (row, trace) in pool.stream(_run_episode, jobs):
            record(row, trace)
