"""A Ctrl-C swallowed where it was raised still stops the command at the next row."""

from __future__ import annotations

import signal

import pytest

from frontier4d import interrupt


def test_a_swallowed_interrupt_is_still_seen() -> None:
    before = signal.getsignal(signal.SIGINT)
    with interrupt.installed():
        interrupt.check()  # nothing yet
        try:
            signal.raise_signal(signal.SIGINT)
        except KeyboardInterrupt:
            pass  # as a C routine that clears errors would
        with pytest.raises(KeyboardInterrupt):
            interrupt.check()
    assert signal.getsignal(signal.SIGINT) is before
    interrupt.check()  # the flag ends with the block


def test_an_ignored_sigint_stays_ignored() -> None:
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with interrupt.installed():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)
