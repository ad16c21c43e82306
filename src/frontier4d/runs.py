"""Run folders: the git revision a run records, and atomic writes."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

_HERE = Path(__file__).resolve().parent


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
    tmp.write_text(text)
    os.replace(tmp, path)
