"""Run folders: what ``train``, ``imitate``, ``evaluate``, ``oracle`` and ``scalability`` write their results
into, written once (:class:`RunFolder`).

A run folder is made (or found) before any work, so a bad ``--out`` fails at once; its record (a JSON
object such as ``config.json``, ``run.json`` or ``oracle.json``) is read back on resume and must match
the run that resumes it, with one error naming the fields that differ (:meth:`RunFolder.resume_record`,
:func:`record_differences`); records are replaced atomically (a reader sees the old file or the new);
results are streamed append-only, one flushed (CSV: synced) line at a time (:meth:`RunFolder.append_csv`,
:meth:`RunFolder.append_jsonl`); and the source revision is stamped by :func:`git_commit` (evaluations)
or :func:`git_revision` (training runs, with ``-dirty``).

Each command keeps its own file names and record fields; errors are ``error`` (ConfigError unless the
command passes another: the evaluation commands pass ``EvaluationError``), and a ``--resume`` that
cannot read its record is a CheckpointError (:meth:`RunFolder.read_resume_record`).

For example (a team evaluation)::

    folder = RunFolder(out, "team evaluation folder", EvaluationError).create()
    folder.resume_record("team_run.json", record, keys=("seed", "robots", "env_config"))
    folder.write_record("team_run.json", {**record, "git_revision": git_commit()})
    with folder.append_csv("episodes.csv", COLUMNS) as rows:
        rows.write_cells([...])
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from frontier4d.errors import CheckpointError, ConfigError

_HERE = Path(__file__).resolve().parent

CONFIG_JSON = "config.json"
"""The record of a training run (``train``, ``imitate``): its configuration, seed, maps and revision."""


def git_commit() -> str | None:
    """The checked-out commit of the source tree frontier4d runs from; None outside a git checkout."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=_HERE, capture_output=True, text=True, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    return out.stdout.strip() or None


def git_revision() -> str:
    """:func:`git_commit` with ``-dirty`` when tracked files differ from it; ``"unknown"`` outside git
    (what a training run records)."""
    rev = git_commit()
    if rev is None:
        return "unknown"
    try:
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=_HERE,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev + ("-dirty" if dirty else "")


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``path`` through a temporary file and a rename: a reader sees the old text or the new."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def atomic_savez(path: Path, compressed: bool = False, **arrays: Any) -> None:
    """``numpy.savez`` (``savez_compressed`` when ``compressed``) of ``arrays`` to ``path`` through a
    temporary file and a rename: a reader sees the old file or the whole new one."""
    tmp = path.with_name(path.name + ".tmp.npz")
    (np.savez_compressed if compressed else np.savez)(tmp, **arrays)
    os.replace(tmp, path)


def record_json(record: Mapping[str, Any], newline: bool = True) -> str:
    """The text of a run record: ``record`` as indented JSON (2 spaces), ending in a newline when asked."""
    return json.dumps(record, indent=2) + ("\n" if newline else "")


def file_problem(path: Path, exc: BaseException) -> str:
    """What is wrong with a file ``path`` that failed to load with ``exc``, in a few words."""
    if not path.exists():
        return "it is missing"
    if path.is_file() and path.stat().st_size == 0:
        return "it is empty"
    root = exc
    while root.__cause__ is not None:
        root = root.__cause__
    # a loader's own CheckpointError already says what is wrong (and names the file)
    text = str(exc) if isinstance(exc, CheckpointError) else f"{type(exc).__name__}: {exc}"
    if "pickle" in text.lower() or "weights_only" in text:  # numpy's / torch's hints on loading a pickle
        return f"it is not a file frontier4d wrote: {type(root).__name__}"  # unsafely do not apply
    text = (text.strip().splitlines() or [type(exc).__name__])[0]
    return text if len(text) <= 200 else text[:197] + "..."


def record_differences(old: Mapping[str, Any], new: Mapping[str, Any], keys: Iterable[str]) -> list[str]:
    """``"key: OLD then, NEW now"`` for every key of ``keys`` whose value differs between the recorded
    ``old`` and the resuming ``new`` record (in ``keys`` order; nested objects name their first differing
    field, ``env_config.sim.laser_range_m: ...``)."""
    return [first_difference(old.get(k), new.get(k), f"{k}.") for k in keys if old.get(k) != new.get(k)]


def first_difference(a: Any, b: Any, prefix: str = "") -> str:
    """``"path: A then, B now"`` for the first (sorted) key where two JSON values differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                return first_difference(a.get(k), b.get(k), f"{prefix}{k}.")
    return f"{prefix.rstrip('.')}: {a!r} then, {b!r} now"


class CsvStream:
    """Rows appended to a CSV file one line at a time, each flushed and synced to disk (a kill loses at
    most the line being written, which the readers drop); the header is written first when the file is
    new or empty."""

    def __init__(self, path: Path, columns: Sequence[str]) -> None:
        self.path = Path(path)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._f = open(self.path, "a", newline="", encoding="utf-8")
        self._w = csv.writer(self._f, lineterminator="\n")
        if new:
            self.write_cells(columns)

    def write_cells(self, cells: Sequence[Any]) -> None:
        """Append one row (``cells`` as ``csv`` writes them) and sync it."""
        self._w.writerow(cells)
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> CsvStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class JsonlStream:
    """JSON records appended to a ``.jsonl`` file, one flushed line each."""

    def __init__(self, path: Path, fresh: bool = False) -> None:
        self.path = Path(path)
        self._f: IO[str] = open(self.path, "w" if fresh else "a")

    def write(self, record: Mapping[str, Any]) -> None:
        self._f.write(json.dumps(record) + "\n")
        self._f.flush()

    def size(self) -> int:
        """Bytes on disk (every record written so far)."""
        self._f.flush()
        return self.path.stat().st_size

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> JsonlStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class RunFolder:
    """The output folder of one run (see the module docstring).

    ``what`` names it in messages (``"run folder"``, ``"oracle folder"``); ``error`` is the exception
    class of its problems (a :class:`~frontier4d.errors.Frontier4DError` subclass taking one message)."""

    def __init__(self, path: str | Path, what: str = "run folder", error: type[Exception] = ConfigError):
        self.path = Path(path)
        self.what = what
        self.error = error

    def file(self, name: str) -> Path:
        return self.path / name

    def create(self) -> RunFolder:
        """Make the folder (and its parents) if needed; an error naming it when it is a file, cannot be
        made or is not writable. Commands call this before any work, so a bad ``--out`` fails at once."""
        out = self.path
        if out.exists() and not out.is_dir():
            raise self.error(f"{out} exists and is not a folder (--out needs a folder)")
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise self.error(f"{out}: cannot create the {self.what} ({exc.strerror or exc})") from None
        if not os.access(out, os.W_OK | os.X_OK):
            raise self.error(f"{out}: the {self.what} is not writable")
        return self

    def check_can_create(self) -> None:
        """Without writing anything: an error when the folder is a file, or the nearest existing folder
        above it is a file or not writable (what :meth:`create` would fail on)."""
        out = self.path
        if out.exists() and not out.is_dir():
            raise self.error(f"--out {out} exists and is not a folder")
        probe = out
        while not probe.exists():  # the nearest existing ancestor must be a writable folder
            probe = probe.parent
        if not probe.is_dir():
            raise self.error(f"--out {out}: {probe} is a file, not a folder")
        if not os.access(probe, os.W_OK | os.X_OK):
            raise self.error(f"--out {out}: {probe} is not writable")

    def check_new(self, name: str, advice: str = "use --resume or a new --out") -> None:
        """ConfigError when the folder already holds a run (its record ``name``): a new run never
        overwrites one."""
        if self.file(name).exists():
            raise ConfigError(f"{self.path} already holds a run ({name}); {advice}")

    def read_record(self, name: str, what: str, dict_keys: tuple[str, ...] = ()) -> dict[str, Any] | None:
        """The record ``name`` (a JSON object), None when there is none. An unreadable file, or one that
        is not an object whose ``dict_keys`` (when present) are objects, is an error saying it is not
        ``what`` (e.g. ``"the record of an oracle run"``) and to use another output folder."""
        path = self.file(name)
        if not path.exists():
            return None
        try:
            rec = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise self.error(f"{path}: unreadable ({exc}); use another output folder") from None
        if not isinstance(rec, dict) or not all(isinstance(rec.get(k, {}), dict) for k in dict_keys):
            raise self.error(f"{path}: not {what}; use another output folder")
        return rec

    def read_resume_record(
        self,
        name: str,
        what: str,
        required: Mapping[str, type | tuple[type, ...]] | Sequence[str] = (),
        kind: str | None = None,
    ) -> dict[str, Any]:
        """The record a ``--resume`` continues from (``config.json`` of a training run); a CheckpointError
        naming what is wrong: the folder is a file or lacks ``name``, the file is unreadable or not a JSON
        object, its ``kind`` is not ``kind``, or a ``required`` key is missing (a sequence of keys) or
        not of its type (a mapping key -> type; a bool is no int). ``what``: ``"a training run"``."""
        path = self.file(name)
        if self.path.exists() and not self.path.is_dir():
            raise CheckpointError(f"--resume: {self.path} is a file, not {what} folder")
        if not path.is_file():
            raise CheckpointError(f"--resume: {self.path} holds no {name} of {what}")
        try:
            saved = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise CheckpointError(f"--resume: {path} is unreadable ({file_problem(path, exc)})") from exc
        if not isinstance(saved, dict):
            raise CheckpointError(f"--resume: {path} is not {what} config (expected a JSON object)")
        if kind is not None and saved.get("kind") != kind:
            raise CheckpointError(f"--resume: {path} is not {what} (kind {saved.get('kind')!r})")
        if isinstance(required, Mapping):
            bad = [
                k
                for k, t in required.items()
                if not isinstance(saved.get(k), t) or (isinstance(saved.get(k), bool) and t is not bool)
            ]
            if bad:
                what_bad = f"bad or missing {', '.join(bad)}"
                raise CheckpointError(f"--resume: {path} is not {what} config ({what_bad})")
        else:
            missing = [k for k in required if k not in saved]
            if missing:
                raise CheckpointError(f"--resume: {path} is not {what} config (no {', '.join(missing)})")
        return saved

    def write_record(self, name: str, record: Mapping[str, Any], newline: bool = True) -> None:
        """Replace the record ``name`` atomically with ``record`` (:func:`record_json`)."""
        atomic_write_text(self.file(name), record_json(record, newline))

    def resume_record(
        self, name: str, record: Mapping[str, Any], keys: Iterable[str], what: str = "the record of a run"
    ) -> dict[str, Any] | None:
        """The record ``name`` already in the folder (None when there is none), checked to agree with the
        resuming ``record`` on ``keys``: an error naming every field that differs otherwise."""
        old = self.read_record(name, what)
        if old is None:
            return None
        diff = record_differences(old, record, keys)
        if diff:
            raise self.error(
                f"{self.path} holds a run with other settings ({'; '.join(diff)}); use the same settings "
                "to resume or another --out"
            )
        return old

    def append_csv(self, name: str, columns: Sequence[str]) -> CsvStream:
        """A :class:`CsvStream` appending to ``name`` (header ``columns`` when new)."""
        return CsvStream(self.file(name), columns)

    def append_jsonl(self, name: str, fresh: bool = False) -> JsonlStream:
        """A :class:`JsonlStream` appending to ``name`` (emptied first when ``fresh``)."""
        return JsonlStream(self.file(name), fresh)
