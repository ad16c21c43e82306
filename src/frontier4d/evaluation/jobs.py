"""The evaluation's jobs: the :class:`Backend` (how maps, envs, start poses and policies are made; the
tests swap in fakes), the loaded maps and the map x trial x policy :class:`Job` list (:func:`build_jobs`)."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from frontier4d.config import EnvConfig
from frontier4d.env import ExploreEnv, sample_start_pose
from frontier4d.env.local import make_env_from_id
from frontier4d.errors import ConfigError, MapError
from frontier4d.evaluation.seeding import trial_seeds
from frontier4d.maps import load_map, resolve_map_specs
from frontier4d.policies import make_policy

# --------------------------------------------------------------------------------------------- backend


def _real_make_env(env_config: EnvConfig) -> Any:

    return ExploreEnv(config=env_config)


def _real_make_named_env(env_id: str, env_config: EnvConfig) -> Any:

    return make_env_from_id(env_id, env_config)


def _real_load_map(spec: str, meter2pixel: int) -> Any:

    return load_map(spec, meter2pixel=meter2pixel)


def _real_resolve_specs(specs: list[str]) -> list[str]:

    return resolve_map_specs(specs)


def _real_sample_start(occ_map: Any, sim_config: Any, rng: Any) -> tuple[float, float, float]:

    return sample_start_pose(occ_map, sim_config, rng)


def _real_make_policy(name: str, kwargs: dict) -> Any:

    return make_policy(name, **kwargs)


@dataclass(frozen=True)
class Backend:
    """Where the harness gets its environment, maps, start poses and policies.

    The default is the real :mod:`frontier4d.env`, :mod:`frontier4d.maps` and :mod:`frontier4d.policies`;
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
class MapEntry:
    key: str  # spec string (or "<object:name>" for an OccupancyMap passed in directly)
    name: str
    occ_map: Any
    spec: str | None


def policy_names(policies: str | Sequence[str]) -> list[str]:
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


def load_maps(maps: Iterable[Any], env_config: EnvConfig, backend: Backend) -> list[MapEntry]:
    items = list(maps) if not isinstance(maps, (str, Path)) else [maps]
    if not items:
        raise MapError("no map given (e.g. --maps generated:0)")
    objects = [m for m in items if not isinstance(m, (str, Path))]
    specs = [str(m) for m in items if isinstance(m, (str, Path))]
    entries: list[MapEntry] = []
    for spec in backend.resolve_specs(specs) if specs else []:
        occ = backend.load_map(spec, env_config.sim.meter2pixel)
        entries.append(MapEntry(key=spec, name=occ.name or Path(spec).stem, occ_map=occ, spec=spec))
    for occ in objects:
        if not hasattr(occ, "grid"):
            raise MapError(f"not a map specification or OccupancyMap: {occ!r}")
        name = occ.name or "map"
        entries.append(MapEntry(key=f"<object:{name}>", name=name, occ_map=occ, spec=None))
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


def normalise_policy_kwargs(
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
    entries: list[MapEntry],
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
    (:mod:`frontier4d.evaluation.starts`) instead of the seeded draws; a map has as many trials as poses."""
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
