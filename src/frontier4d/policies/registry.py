"""One protocol for every exploration policy (random, greedy, cost, weight, dgcnn, cnn).

A policy is bound to an environment episode by ``reset(env, seed)`` and then answers ``act(obs)`` with an
action: for the frontier environment, the index of a row of ``obs["points"]`` whose ``frontier_mask`` is 1.
Policies that need more than the observation (the cost method's information gain reads the belief map)
read it from ``env.unwrapped`` after ``reset``; the evaluation harness treats every policy identically.
"""

from __future__ import annotations

import inspect
import warnings
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

from frontier4d.errors import ConfigError, Frontier4DWarning


@runtime_checkable
class Policy(Protocol):
    name: str

    def reset(self, env: Any = None, seed: int | None = None) -> None:
        """Start a new episode (bind to ``env``; reseed any internal randomness)."""

    def act(self, obs: Any) -> int:
        """Choose an action for the observation."""


_REGISTRY: dict[str, Callable[..., Policy]] = {}


def register_policy(name: str) -> Callable[[Callable[..., Policy]], Callable[..., Policy]]:
    """Decorator: make a policy factory available to :func:`make_policy` under ``name``. A name taken by
    a factory of another module or name is replaced, with a :class:`~frontier4d.errors.Frontier4DWarning`
    (importing the same module again is silent)."""

    def deco(factory: Callable[..., Policy]) -> Callable[..., Policy]:
        old = _REGISTRY.get(name)
        if old is not None and _origin(old) != _origin(factory):
            warnings.warn(
                f"policy {name!r} of {'.'.join(_origin(old))} is replaced by {'.'.join(_origin(factory))}",
                Frontier4DWarning,
                stacklevel=2,
            )
        _REGISTRY[name] = factory
        return factory

    return deco


def _origin(factory: Any) -> tuple[str, str]:
    return (str(getattr(factory, "__module__", "?")), str(getattr(factory, "__qualname__", repr(factory))))


def available_policies() -> list[str]:
    _load_builtin()
    return sorted(_REGISTRY)


def policy_factory(name: str) -> Callable[..., Policy] | None:
    """The factory registered as ``name`` (the built-in policies loaded first); None when there is none."""
    _load_builtin()
    return _REGISTRY.get(name)


def policy_options(name: str) -> list[str] | None:
    """The keyword options the factory of policy ``name`` takes (None: it takes any ``**kwargs``)."""
    _load_builtin()
    if name not in _REGISTRY:
        raise ConfigError(f"unknown policy {name!r}; available: {', '.join(sorted(_REGISTRY))}")
    params = inspect.signature(_REGISTRY[name]).parameters.values()
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return None
    keyword = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    return [p.name for p in params if p.kind in keyword]


def make_policy(name: str, **kwargs: Any) -> Policy:
    """Build the policy registered as ``name`` (e.g. ``"greedy"``) with its keyword options.

    An unknown name, an option the policy does not take, or an option value its factory rejects
    (TypeError / ValueError) is a ConfigError naming the policy.
    """
    options = policy_options(name)
    if options is not None:
        unknown = sorted(set(kwargs) - set(options))
        if unknown:
            takes = ", ".join(options) if options else "none"
            raise ConfigError(f"policy {name!r} has no option(s) {', '.join(unknown)}; its options: {takes}")
    try:
        return _REGISTRY[name](**kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"policy {name!r} with {kwargs}: {exc}") from None


def import_policy_module(spec: str) -> str:
    """Import a module that registers policies (:func:`register_policy`); returns the spec in the form
    every worker process can import again: an importable module name as given, or a ``.py`` file as
    its absolute path (loaded as module ``frontier4d_user_<stem>_<hash of the path>``, so two files of
    one name in different folders are two modules). Importing twice is a no-op. A
    module that cannot be imported, or raises while it runs, is a ConfigError naming it."""
    import hashlib
    import importlib
    import importlib.util
    import sys
    from pathlib import Path

    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(f"a policy module must be a module name or a .py file, got {spec!r}")
    is_file = spec.endswith(".py") or "/" in spec or "\\" in spec
    if is_file:
        path = Path(spec).expanduser().resolve()
        digest = hashlib.sha1(str(path).encode("utf-8")).hexdigest()[:10]
        name = f"frontier4d_user_{path.stem}_{digest}"
        if name in sys.modules:
            return str(path)
        if not path.is_file():
            raise ConfigError(f"policy module {spec}: file not found")
    elif spec in sys.modules:
        return spec
    try:
        if is_file:
            loaded = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(loaded)
            sys.modules[name] = module
            try:
                loaded.loader.exec_module(module)
            except BaseException:
                del sys.modules[name]
                raise
        else:
            importlib.import_module(spec)
    except Exception as exc:  # ImportError, SyntaxError, or whatever the module itself raises
        raise ConfigError(f"policy module {spec}: cannot import it ({type(exc).__name__}: {exc})") from None
    return str(path) if is_file else spec


_BUILTIN_MODULES = (
    "frontier4d.policies.classic",
    "frontier4d.policies.tour",
    "frontier4d.policies.dgcnn",
    "frontier4d.policies.weight",
    "frontier4d.policies.cnn",
)


def _load_builtin() -> None:
    import importlib

    for mod in _BUILTIN_MODULES:
        importlib.import_module(mod)
