"""On-disk records of an evaluation: ``episodes.csv`` (one row per episode, streamed) and the traces.

``episodes.csv`` is appended one flushed row at a time as episodes finish, so an interrupted run loses at
most the episodes that were still running. :func:`read_episodes` repairs a file whose last line was cut
off mid-write (it is dropped, and the file truncated to its last complete line) so a rerun appends
cleanly after it.

Traces (``traces/<map>__<policy>__<trial>.npz``) hold what the figures need of one episode: the
trajectory ``[T, 3]`` (x_m, y_m, theta_rad in the unpadded map frame), the decision points ``[D, 2]`` and
the explored curve ``[K, 2]`` (path_length_m, explored_ratio after each primitive step), as float32.
"""

from __future__ import annotations

import csv
import io
import math
import re
import warnings
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from frontier4d.errors import Frontier4DError, Frontier4DWarning
from frontier4d.runs import CsvStream, RunFolder, atomic_savez

EPISODES_CSV = "episodes.csv"
SUMMARY_CSV = "summary.csv"
SUMMARY_MD = "summary.md"
RUN_JSON = "run.json"
TRACES_DIR = "traces"
MAPS_DIR = "maps"
FIGURES_DIR = "figures"

COLUMNS: tuple[str, ...] = (
    "map",
    "policy",
    "trial",
    "seed",
    "start_x_m",
    "start_y_m",
    "start_theta_rad",
    "success",
    "path_length_m",
    "explored_ratio",
    "decisions",
    "steps",
    "collisions",
    "wall_s",
    "total_path_m",
    "env_seed",
    "policy_seed",
    "termination",
    "error",
)
"""Columns of ``episodes.csv``. ``path_length_m`` is the path length when the explored-ratio goal (95%)
was first reached, empty when it never was; ``total_path_m`` is the path length at the end of the
episode; ``explored_ratio`` is the final explored ratio; ``termination`` is ``goal``, ``no_frontier``,
``truncated``, ``decision_limit`` or ``error``; ``error`` holds ``ExceptionType: message`` when the
episode raised (it then counts as a failure)."""


class EvaluationError(Frontier4DError):
    """An evaluation output folder that cannot be used (foreign file, different run settings, dead worker)."""


def output_folder(path: str | Path, what: str = "output folder") -> Path:
    """``path`` as a Path, created if needed; EvaluationError naming it when it is a file or cannot be made
    (:meth:`frontier4d.runs.RunFolder.create`).

    Commands call this before any work, so a bad ``--out`` fails at once and never after the results.
    """
    return RunFolder(path, what, EvaluationError).create().path


def existing_folder(path: str | Path, what: str) -> Path:
    """``path`` as a Path; EvaluationError naming it when it is not an existing folder."""
    p = Path(path)
    if not p.is_dir():
        problem = "is a file, not a folder" if p.exists() else "does not exist"
        raise EvaluationError(f"{p}: {problem} (expected {what})")
    return p


def episode_key(row: dict[str, Any]) -> tuple[str, str, int]:
    """The identity of an episode within one run: (map, policy, trial)."""
    return (str(row["map"]), str(row["policy"]), int(row["trial"]))


def csv_cell(value: Any) -> str:
    """One CSV cell: empty for None, 1/0 for bools, repr for floats (exact), newlines folded."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)
    return re.sub(r"[\r\n]+", " ", str(value))


def markdown_table(head: list[str], rows: list[list[str]]) -> str:
    """A Markdown table of ``head`` and the string cells of ``rows``, newline-terminated."""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(cells) + " |" for cells in rows]
    return "\n".join(lines) + "\n"


def format_row(row: dict[str, Any]) -> list[str]:
    """The CSV cells of an episode row (floats at full precision, booleans as 1/0, None as empty)."""
    missing = [c for c in COLUMNS if c not in row]
    if missing:
        raise ValueError(f"episode row lacks columns {missing}")
    return [csv_cell(row[c]) for c in COLUMNS]


def outcome_row_ok(row: dict[str, str], numbers: tuple[str, ...], length: str) -> bool:
    """Whether a result row (an episode, an oracle tour) parses: an integer trial, finite numbers (or
    nothing) in the ``numbers`` cells, ``success`` 1 or 0, and a ``length`` cell >= 0 when it is 1."""
    try:
        int(row["trial"])
        for c in numbers:
            if row[c] != "" and not math.isfinite(float(row[c])):
                return False
        if row[length] != "" and float(row[length]) < 0:
            return False
    except ValueError:
        return False
    return row["success"] in ("0", "1") and (row["success"] == "0" or row[length] != "")


_EPISODE_NUMBERS = ("seed", "start_x_m", "start_y_m", "start_theta_rad", "path_length_m", "explored_ratio")
_EPISODE_NUMBERS += ("decisions", "steps", "collisions", "wall_s", "total_path_m")


def _episode_ok(row: dict[str, str]) -> bool:
    """A row :func:`read_episodes` keeps (:func:`outcome_row_ok`)."""
    return outcome_row_ok(row, _EPISODE_NUMBERS, "path_length_m")


def read_stream_csv(
    path: Path,
    columns: tuple[str, ...],
    *,
    repair: bool = False,
    kind: str = "an episodes file",
    row_ok: Callable[[dict[str, str]], bool] | None = None,
    advise: bool | None = None,
) -> list[dict[str, str]]:
    """Rows of a CSV streamed one flushed line at a time (``episodes.csv``, ``oracle.csv``), as string
    dicts; a cut-off last line is dropped, and so is any damaged line.

    Args:
        path: the CSV file (a missing or empty file gives ``[]``).
        columns: the header the file must have.
        repair: also truncate the file to its last complete line, so appending continues cleanly (only
            once its header is known to be ``columns``: a foreign file is never cut).
        kind: what the file is, for the error message.
        row_ok: rows it rejects (cells that do not parse) count as damaged lines too.
        advise: end a "not this kind of file" error with "use another output folder" (default: when
            ``repair``, i.e. for a run that would append to the file).

    Raises:
        EvaluationError: the path is a folder, the file is not UTF-8 text, or its header is not
            ``columns``.
    """
    path = Path(path)
    if not path.exists():
        return []
    if path.is_dir():
        raise EvaluationError(f"{path}: is a folder, not {kind}")
    data = path.read_bytes()
    if not data:
        return []
    cut = len(data) if data.endswith(b"\n") else data.rfind(b"\n") + 1
    advice = "; use another output folder" if (repair if advise is None else advise) else ""
    try:
        text = data[:cut].decode("utf-8")
    except UnicodeDecodeError:
        raise EvaluationError(f"{path}: not {kind} (not UTF-8 text){advice}") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    header = next(reader, None)
    if header is None:  # a header cut off mid-write: repairable only if it is the start of ours
        if not ",".join(columns).encode().startswith(data.rstrip(b"\r")):
            raise EvaluationError(f"{path}: not {kind} of this frontier4d version{advice}")
    elif tuple(header) != columns:
        raise EvaluationError(
            f"{path}: not {kind} of this frontier4d version (columns {header[:4]}...){advice}"
        )
    if repair and cut < len(data):
        with open(path, "r+b") as f:
            f.truncate(cut)
    rows, damaged = [], 0
    for line in reader:
        if len(line) != len(columns):  # a damaged line (e.g. a crash during an earlier repair): skip it
            damaged += 1
            continue
        row = dict(zip(columns, line, strict=True))
        if row_ok is None or row_ok(row):
            rows.append(row)
        else:
            damaged += 1
    if damaged:
        warnings.warn(f"{path}: skipped {damaged} damaged line(s)", Frontier4DWarning, stacklevel=2)
    return rows


def read_run_record(path: Path, what: str, dict_keys: tuple[str, ...] = ()) -> dict[str, Any] | None:
    """The JSON object a run keeps beside its results (``run.json``, ``oracle.json``,
    ``scalability.json``), None when there is none; an unreadable file, or one that is not ``what``, is
    an EvaluationError (:meth:`frontier4d.runs.RunFolder.read_record`)."""
    path = Path(path)
    return RunFolder(path.parent, error=EvaluationError).read_record(path.name, what, dict_keys)


def read_episodes(path: Path, *, repair: bool = False) -> list[dict[str, str]]:
    """Rows of an ``episodes.csv`` (:func:`read_stream_csv` with this harness's :data:`COLUMNS`; a row
    whose numbers do not parse is a damaged line). An episode recorded twice (the same map, policy and
    trial: files joined by hand; the harness never writes one twice) counts once, as its last row,
    with a warning, so every reader (summary, figures, compare) sees the same episodes."""
    rows = read_stream_csv(path, COLUMNS, repair=repair, row_ok=_episode_ok)
    last = {episode_key(r): i for i, r in enumerate(rows)}
    if len(last) == len(rows):
        return rows
    warnings.warn(
        f"{path}: {len(rows) - len(last)} episode(s) recorded twice (same map, policy and trial); "
        "the last row of each is used",
        Frontier4DWarning,
        stacklevel=1,  # one place: said once per file, however many readers (summary, figures) ask
    )
    keep = set(last.values())
    return [r for i, r in enumerate(rows) if i in keep]


class EpisodeWriter(CsvStream):
    """Appends episode rows to ``episodes.csv``, flushing and syncing each one."""

    def __init__(self, path: Path) -> None:
        super().__init__(path, COLUMNS)

    def write(self, row: dict[str, Any]) -> None:
        self.write_cells(format_row(row))


def safe_name(name: str) -> str:
    """A file-name-safe version of a map or policy name."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name) or "_"


def trace_path(out_dir: Path, map_name: str, policy: str, trial: int) -> Path:
    return Path(out_dir) / TRACES_DIR / f"{safe_name(map_name)}__{safe_name(policy)}__{int(trial)}.npz"


def _as_array(values: Any, width: int) -> np.ndarray:
    arr = np.asarray(values if values is not None else [], dtype=np.float32)
    if arr.size == 0:
        return np.zeros((0, width), dtype=np.float32)
    return arr.reshape(-1, width)


def save_trace(
    path: Path,
    *,
    trajectory: Any,
    decision_points: Any,
    explored_curve: Any,
    start_pose: tuple[float, float, float],
) -> None:
    """Write one episode's trace atomically (temporary file + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_savez(
        path,
        compressed=True,
        trajectory=_as_array(trajectory, 3),
        decision_points=_as_array(decision_points, 2),
        explored_curve=_as_array(explored_curve, 2),
        start_pose=np.asarray(start_pose, dtype=np.float64),
    )


TRACE_KEYS: tuple[str, ...] = ("trajectory", "decision_points", "explored_curve", "start_pose")
"""The arrays of a trace file (:func:`save_trace`)."""


def load_trace(path: Path) -> dict[str, np.ndarray]:
    """The arrays written by :func:`save_trace`; EvaluationError naming the file when it is unreadable or
    lacks one of :data:`TRACE_KEYS`."""
    try:
        with np.load(path) as z:
            out = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        why = str(exc) or type(exc).__name__
        raise EvaluationError(f"{path}: unreadable trace ({why}); delete it to redraw without it") from None
    missing = [k for k in TRACE_KEYS if k not in out]
    if missing:
        raise EvaluationError(
            f"{path}: not a trace (no {', '.join(missing)}); delete it to redraw without it"
        )
    return out


def save_map_grid(out_dir: Path, name: str, grid: np.ndarray, resolution_m: float) -> Path:
    """Keep the ground truth of an evaluated map next to the results (for the trajectory figures)."""
    path = Path(out_dir) / MAPS_DIR / f"{safe_name(name)}.npz"
    if path.exists():
        try:
            load_map_grid(out_dir, name)
        except EvaluationError:  # a damaged copy (a crash, a user's edit): write it again
            path.unlink()
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_savez(
            path, compressed=True, grid=np.asarray(grid, dtype=np.uint8), resolution_m=float(resolution_m)
        )
    return path


def load_map_grid(out_dir: Path, name: str) -> tuple[np.ndarray, float] | None:
    path = Path(out_dir) / MAPS_DIR / f"{safe_name(name)}.npz"
    if not path.exists():
        return None
    try:
        with np.load(path) as z:
            return z["grid"], float(z["resolution_m"])
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        why = str(exc) or type(exc).__name__
        raise EvaluationError(f"{path}: unreadable map grid ({why}); delete it to redraw") from None
