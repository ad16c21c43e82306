"""``KEY=VALUE`` settings from the command line, parsed in one place.

Three flags take them, each with its own key and value grammar (kept as they were):

* ``--env FIELD=VALUE`` (:func:`override`): ``FIELD`` is a dotted path into nested config dataclasses
  (``sim.laser_range_m=4``); the value is JSON without ``NaN`` / ``Infinity`` (:func:`parse_value`), else
  the text as given; the config's own ``validate()`` checks the result after every item.
* ``--set FIELD=VALUE`` (:func:`apply_set`): a field of one flat config (``DQNConfig``, ``ImitateConfig``);
  the value is JSON (``NaN`` allowed, as ``json`` reads it), else the text as given, and must have the
  type of the field's default (:func:`typed_value`: an integer is a number too; a string field takes the
  text as given).
* ``--option POLICY.NAME=VALUE`` (:func:`option_value` for the value; the key is checked against the
  policies' signatures in :mod:`frontier4d.cli.run_args`): JSON, else a number as Python writes it
  (``.5``, ``+3``, ``05``), else the text.

Every malformed item is one :class:`~frontier4d.errors.ConfigError` naming the flag and the item.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

from frontier4d.errors import ConfigError


def split_item(item: str, flag: str, example: str) -> tuple[list[str], str]:
    """``KEY=VALUE`` -> (the dotted key's names, the raw value); ConfigError when there is no ``=`` or a
    name of the key is empty."""
    path, sep, raw = item.partition("=")
    names = path.strip().split(".")
    if not sep or not all(names):
        raise ConfigError(f"{flag} {item!r}: expected {example}")
    return names, raw


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a setting")  # NaN / Infinity: kept as text, refused by the type check


def parse_value(raw: str, *, constants: bool = False) -> Any:
    """The value of ``KEY=raw``: JSON (``4``, ``true``, ``null``, ``[1, 2]``, ``"text"``), else the text as
    given. ``NaN`` / ``Infinity`` are JSON only with ``constants`` (else they stay text)."""
    try:
        return json.loads(raw) if constants else json.loads(raw, parse_constant=_no_constant)
    except ValueError:
        return raw


def option_value(raw: str) -> Any:
    """An ``--option`` value: JSON, else a number as Python writes it (``.5``, ``+3``, ``05``), else the
    text itself."""
    try:
        return json.loads(raw)
    except ValueError:
        pass
    for cast in (int, float):
        try:
            return cast(raw)
        except ValueError:
            pass
    return raw


def replace_path(cfg: Any, names: list[str], value: Any, where: str) -> Any:
    """``cfg`` with the field at the dotted path ``names`` set to ``value`` (a list for a tuple field is
    made a tuple, an integer for a float field a float); ConfigError naming ``where`` for an unknown
    field, a path through a field that is not a config, or a value for a whole nested config."""
    fields = {f.name: f for f in dataclasses.fields(cfg)}
    name = names[0]
    if name not in fields:
        known = ", ".join(sorted(fields))
        raise ConfigError(f"{where}: {type(cfg).__name__} has no field {name!r} (fields: {known})")
    current = getattr(cfg, name)
    if len(names) > 1:
        if not dataclasses.is_dataclass(current):
            raise ConfigError(f"{where}: {type(cfg).__name__}.{name} is not a config with fields")
        return dataclasses.replace(cfg, **{name: replace_path(current, names[1:], value, where)})
    if dataclasses.is_dataclass(current):
        sub = ", ".join(f"{name}.{f.name}" for f in dataclasses.fields(current))
        raise ConfigError(f"{where}: {type(cfg).__name__}.{name} is a config; set one of its fields ({sub})")
    if isinstance(current, tuple) and isinstance(value, list):
        value = tuple(value)
    elif isinstance(current, float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)  # `=3` and `=3.0` are one setting (run.json compares them)
    return dataclasses.replace(cfg, **{name: value})


def override(cfg: Any, items: list[str], flag: str = "--env") -> Any:
    """``cfg`` (a frozen config dataclass) with ``--env``-style ``FIELD=VALUE`` items applied, then
    validated: ``FIELD`` is a dotted path into nested configs (``sim.laser_range_m=4``,
    ``explored_ratio_goal=0.9``); a value is JSON (``4``, ``true``, ``null``; not ``NaN`` or
    ``Infinity``), else the text as given. A malformed item, an unknown field, a nested config given a
    value, or a value its config rejects is a ConfigError naming ``flag`` and the item."""
    for item in items:
        names, raw = split_item(item, flag, "FIELD=VALUE, e.g. sim.laser_range_m=4")
        cfg = apply_value(cfg, names, parse_value(raw), f"{flag} {item}")
    return cfg.validate()


def apply_value(cfg: Any, names: list[str], value: Any, where: str) -> Any:
    """``cfg`` with the field at the dotted path ``names`` set to ``value`` (:func:`replace_path`) and
    validated; a value its config rejects is a ConfigError naming ``where``. One ``--env`` item of
    :func:`override`, or one setting of ``ImitateConfig.env``."""
    cfg = replace_path(cfg, names, value, where)
    try:
        cfg.validate()
    except (ConfigError, TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return cfg


def typed_value(item: str, default: Any, value: Any, raw: str, flag: str = "--set") -> Any:
    """``value`` of ``flag item`` checked against the type of the field's ``default`` (an integer is a
    number too; a string field takes the text as given); fields of other types are left to
    ``validate()``."""
    if isinstance(default, str):
        return value if isinstance(value, str) else raw
    if isinstance(default, bool):
        ok, what = isinstance(value, bool), "true or false"
    elif isinstance(default, int):
        ok, what = isinstance(value, int) and not isinstance(value, bool), "an integer"
    elif isinstance(default, float):
        ok, what = isinstance(value, (int, float)) and not isinstance(value, bool), "a number"
        value = float(value) if ok else value
    elif isinstance(default, dict):
        ok, what = isinstance(value, dict), "a JSON object"
    else:
        return value
    if not ok:
        like = "" if isinstance(default, dict) else f", like the default {json.dumps(default)}"
        raise ConfigError(f"{flag} {item}: expected {what}{like}")
    return value


def set_value(raw: str) -> Any:
    """The value of ``--set FIELD=raw``: JSON (``NaN`` included), else the text as given."""
    return parse_value(raw, constants=True)


def apply_set(cfg: Any, items: list[str], flag: str = "--set") -> Any:
    """``cfg`` (a flat config dataclass with ``validate()``) with ``--set FIELD=VALUE`` items applied
    (:func:`set_value`, checked by :func:`typed_value`), validated; a malformed item or an unknown field
    is a ConfigError."""
    fields = {f.name for f in dataclasses.fields(cfg)}
    kw = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"{flag} expects FIELD=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        if k not in fields:
            known = ", ".join(sorted(fields))
            raise ConfigError(f"{flag}: unknown {type(cfg).__name__} field {k!r} (fields: {known})")
        kw[k] = typed_value(item, getattr(cfg, k), set_value(v), v, flag)
    try:
        return dataclasses.replace(cfg, **kw).validate()
    except (TypeError, ValueError) as exc:  # e.g. a nested dict field with a bad entry
        raise ConfigError(f"{flag} {' '.join(items)}: {exc}") from None
