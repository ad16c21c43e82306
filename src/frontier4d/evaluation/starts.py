"""Start poses given by the user instead of drawn from the seed (``evaluate --starts``, ``oracle --starts``).

A starts file is a CSV with the header ``map,x_m,y_m,theta_rad``: one row per start, in the map's own
metric frame (the frame of ``start_x_m`` / ``start_y_m`` in ``episodes.csv``: x along the columns, y
along the rows, from the grid's top-left corner). ``map`` is the map's name as the run reports it
(``episodes.csv``'s ``map`` column, ``frontier4d maps info``). Trial ``t`` of a map starts from its
``t``-th row, or, when the file has a ``trial`` column, from the row of trial ``t`` (every trial from
0 up, one pose each; rows in any order); the laser noise and the policies' own randomness still come
from ``--seed``. Blank lines and lines starting with ``#`` are skipped. An ``episodes.csv`` works as a
starts file too: its ``start_x_m``, ``start_y_m``, ``start_theta_rad`` and ``trial`` columns are read.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from frontier4d.config import check_int
from frontier4d.errors import ConfigError, Frontier4DError
from frontier4d.sim import Simulator

Starts = dict[str, list[tuple[float, float, float]]]
"""Start poses per map name, trial order: ``{"map": [(x_m, y_m, theta_rad), ...]}``."""

COLUMNS = ("map", "x_m", "y_m", "theta_rad")
EPISODE_COLUMNS = ("map", "start_x_m", "start_y_m", "start_theta_rad")


def read_starts(path: str | Path) -> Starts:
    """The starts of a CSV file (see the module docstring); a missing file, a missing column, a bad
    number, or trial numbers with a gap or two poses is a ConfigError naming the file and line."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")  # a spreadsheet's byte-order mark is not a column name
    except FileNotFoundError:
        raise ConfigError(f"starts file {p}: not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"starts file {p}: unreadable ({exc})") from None
    lines = [
        (i, ln) for i, ln in enumerate(text.splitlines(), 1) if ln.strip() and not ln.lstrip().startswith("#")
    ]
    if not lines:
        raise ConfigError(f"starts file {p}: no starts (expected a header {','.join(COLUMNS)} and rows)")
    header = [h.strip() for h in next(csv.reader([lines[0][1]]))]
    for cols in (COLUMNS, EPISODE_COLUMNS):
        if all(c in header for c in cols):
            break
    else:
        raise ConfigError(
            f"starts file {p}: line {lines[0][0]} must be a header with the columns {', '.join(COLUMNS)}, "
            f"got {', '.join(header)}"
        )
    idx = [header.index(c) for c in cols]
    trial_col = header.index("trial") if "trial" in header else None
    by_trial: dict[str, dict[int, tuple[tuple[float, float, float], int]]] = {}
    in_order: Starts = {}
    for line_no, raw in lines[1:]:
        row = next(csv.reader([raw]))
        if len(row) < len(header):
            raise ConfigError(
                f"starts file {p}: line {line_no} has {len(row)} fields, the header {len(header)}"
            )
        name = row[idx[0]].strip()
        if not name:
            raise ConfigError(f"starts file {p}: line {line_no} names no map")
        try:
            pose = tuple(float(row[i]) for i in idx[1:])
        except ValueError:
            raise ConfigError(
                f"starts file {p}: line {line_no}: {', '.join(cols[1:])} must be numbers, "
                f"got {', '.join(row[i] for i in idx[1:])}"
            ) from None
        if not all(math.isfinite(v) for v in pose):
            raise ConfigError(f"starts file {p}: line {line_no}: the pose must be finite, got {pose}")
        if trial_col is None:
            in_order.setdefault(name, []).append(pose)  # type: ignore[arg-type]
            continue
        # a trial column (an episodes.csv: one row per policy) puts the pose at its trial, in any order
        t_raw = row[trial_col].strip()
        if not t_raw.isdigit():
            raise ConfigError(
                f"starts file {p}: line {line_no}: trial must be an integer >= 0, got {t_raw!r}"
            )
        t = int(t_raw)
        prev = by_trial.setdefault(name, {}).get(t)
        if prev is not None and prev[0] != pose:
            raise ConfigError(
                f"starts file {p}: line {line_no}: trial {t} of map {name!r} starts at {pose}, but line "
                f"{prev[1]} gives it {prev[0]}"
            )
        by_trial[name].setdefault(t, (pose, line_no))  # type: ignore[arg-type]
    for name, trials in by_trial.items():
        gaps = sorted(set(range(max(trials) + 1)) - set(trials))
        if gaps:
            raise ConfigError(
                f"starts file {p}: map {name!r} has no start for trial {gaps[0]} (its trials must be "
                f"0..{max(trials)}, one start each)"
            )
        in_order[name] = [trials[t][0] for t in range(len(trials))]
    if not in_order:
        raise ConfigError(f"starts file {p}: a header but no start")
    return in_order


def trials_and_starts(trials: Any, starts: Any, max_trials: int) -> tuple[int, Starts | None]:
    """(trials, starts) of a run that takes either a trial count or given starts
    (:func:`normalise_starts`; then the trials are its longest map's): both given, or a bad count, is a
    ConfigError."""
    if starts is not None:
        if trials is not None:
            raise ConfigError("give either trials or starts: with starts, a map has one trial per pose")
        starts = normalise_starts(starts)
        trials = starts_trials(starts, max_trials)
    return check_int("trials", trials, 1, max_trials), starts


def starts_record(starts: Starts | None) -> dict[str, list[list[float]]] | None:
    """Given starts as ``run.json`` / ``oracle.json`` record them (None: the seeded draws)."""
    return None if starts is None else {k: [list(v) for v in poses] for k, poses in starts.items()}


def starts_trials(starts: Starts, max_trials: int) -> int:
    """The number of trials a run from ``starts`` has (its longest map), at most ``max_trials``."""
    for name, poses in starts.items():
        if len(poses) > max_trials:
            raise ConfigError(f"starts for map {name!r}: {len(poses)} poses, at most {max_trials}")
    return max(len(v) for v in starts.values())


def normalise_starts(starts: Any) -> Starts:
    """``starts`` (a starts file's path, or a mapping of map name to poses) as :data:`Starts`."""
    if isinstance(starts, (str, Path)):
        return read_starts(starts)
    if not isinstance(starts, Mapping) or not starts:
        raise ConfigError(
            f"starts must be a starts file or a non-empty mapping of map name to poses, got {starts!r}"
        )
    out: Starts = {}
    for name, poses in starts.items():
        if (
            not isinstance(name, str)
            or not isinstance(poses, Sequence)
            or isinstance(poses, str)
            or not poses
        ):
            raise ConfigError(f"starts[{name!r}] must be a non-empty list of (x_m, y_m, theta_rad) poses")
        rows = []
        for pose in poses:
            try:
                x, y, th = (float(v) for v in pose)
            except (TypeError, ValueError):
                raise ConfigError(
                    f"starts[{name!r}]: {pose!r} is not three numbers (x_m, y_m, theta_rad)"
                ) from None
            if not all(math.isfinite(v) for v in (x, y, th)):
                raise ConfigError(f"starts[{name!r}]: the pose must be finite, got {pose!r}")
            rows.append((x, y, th))
        out[name] = rows
    return out


def check_starts(starts: Starts, maps: Mapping[str, Any], sim_config: Any, max_trials: int) -> Starts:
    """``starts`` for exactly the maps ``maps`` (name -> OccupancyMap), every pose one the simulator
    accepts (inside the map, the robot's disc clear of obstacles): else a ConfigError naming the map and
    the start. Poses are checked on the real simulator, so a run fails here, not episode by episode."""

    unknown = sorted(set(starts) - set(maps))
    if unknown:
        raise ConfigError(
            f"starts for {', '.join(map(repr, unknown))}, which is not among the maps of the run "
            f"({', '.join(sorted(maps))})"
        )
    missing = sorted(set(maps) - set(starts))
    if missing:
        raise ConfigError(f"no start given for map(s) {', '.join(map(repr, missing))}")
    starts_trials(starts, max_trials)
    for name, poses in starts.items():
        sim = Simulator(maps[name], sim_config, np.random.default_rng(0))
        for t, pose in enumerate(poses):
            try:
                sim.check_start_pose(pose)
            except Frontier4DError as exc:
                raise ConfigError(f"start {t} of map {name!r}: {exc}") from None
    return starts
