"""Drop numba's on-disk caches when any frontier4d source file changed.

numba (``cache=True``) checks a cached function against its own file's timestamp only; its documentation
lists as a limitation that changes to jitted functions of *other* files, called from the cached one,
are not noticed. In a development checkout this showed as a failing numba == numpy property test
(``segment_blocked_numba`` disagreed with the numpy reference on a direction of component -1.2e-16, the
case the ``DIR_EPS`` rule handles), only after ``classic.information_gain`` had run in the same process.
Deleting the cache files cured it. So the package keeps one stamp, a hash of every source file, in
``frontier4d/__pycache__/numba-sources.sha1``; when it differs at import, every ``*.nbi`` / ``*.nbc``
under the package is deleted and the stamp is rewritten. A read-only install is left alone.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
STAMP = PACKAGE / "__pycache__" / "numba-sources.sha1"


def sources_digest(root: Path = PACKAGE) -> str:
    """SHA-1 over the relative path and bytes of every ``*.py`` file under ``root``."""
    h = hashlib.sha1()
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def purge_stale_caches(root: Path = PACKAGE, stamp: Path | None = None) -> bool:
    """Delete the numba cache files under ``root`` when its sources changed since the stamp was written.
    Returns True when it purged. Any OS error (read-only install, a race with another process) is
    ignored: numba then recompiles or uses what it finds, as it would without this."""
    stamp = stamp or root / "__pycache__" / STAMP.name
    try:
        digest = sources_digest(root)
        if stamp.is_file() and stamp.read_text().strip() == digest:
            return False
        for f in [*root.rglob("*.nbi"), *root.rglob("*.nbc")]:
            f.unlink(missing_ok=True)
        stamp.parent.mkdir(parents=True, exist_ok=True)
        tmp = stamp.with_name(stamp.name + ".tmp")
        tmp.write_text(digest + "\n")
        tmp.replace(stamp)
        return True
    except OSError:
        return False
