"""A Ctrl-C that is not lost.

Python turns SIGINT into a KeyboardInterrupt raised wherever the main thread is; raised inside a C
routine that clears errors (an attribute probe in a C extension, for one), it vanishes, and the command
runs on. Measured: ``frontier4d evaluate --workers 1`` on small maps, interrupted mid-run, finished its
18 episodes in 4 of 24 tries. :func:`installed` keeps a flag beside the KeyboardInterrupt, and the loops
that write results call :func:`check` between items, so a swallowed interrupt still stops the command at
the next row, with every finished row kept.

Raised inside a compiled routine's dispatcher (numba's, for one), the KeyboardInterrupt comes out as
another error, a ``SystemError`` ("returned a result with an exception set"). The loops that record a
failing item as a failure call :func:`check` first, so such an item is not recorded: it is run again when
the command resumes.
"""

from __future__ import annotations

import contextlib
import signal
import threading

_requested = False


def _handler(signum, frame) -> None:
    global _requested
    _requested = True
    raise KeyboardInterrupt


@contextlib.contextmanager
def installed():
    """SIGINT sets the flag and raises KeyboardInterrupt while the block runs (main thread only;
    elsewhere, when SIGINT is ignored, or inside a block already installed, the handlers and the flag
    are left as they are: the CLI installs it, and so do the library's loops that record results)."""
    global _requested
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    prev = signal.getsignal(signal.SIGINT)
    if prev is signal.SIG_IGN or prev is _handler:
        yield
        return
    _requested = False
    signal.signal(signal.SIGINT, _handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, prev)
        _requested = False


def check() -> None:
    """KeyboardInterrupt if a Ctrl-C came while :func:`installed` was active, even one swallowed."""
    if _requested:
        raise KeyboardInterrupt
