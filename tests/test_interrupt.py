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


def test_an_inner_block_keeps_the_outer_flag() -> None:
    with interrupt.installed():
        try:
            with interrupt.installed():
                signal.raise_signal(signal.SIGINT)
        except KeyboardInterrupt:
            pass
        with pytest.raises(KeyboardInterrupt):
            interrupt.check()


def test_an_ignored_sigint_stays_ignored() -> None:
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with interrupt.installed():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)


def _disguised_interrupt(*args, **kwargs):
    """What numba's dispatcher does with a KeyboardInterrupt raised while it runs: a SystemError."""
    try:
        signal.raise_signal(signal.SIGINT)
    except KeyboardInterrupt:
        pass
    raise SystemError("CPUDispatcher(<function _kernel>) returned a result with an exception set")


def test_an_episode_failing_because_of_an_interrupt_is_not_recorded(tmp_path, monkeypatch) -> None:
    """Seen in CI: a SIGINT during a numba call turned into a SystemError, recorded as the episode's
    error row; the resumed run kept that row instead of running the episode again."""
    from frontier4d.evaluation import harness, read_episodes, workers

    real = workers.run_episode
    calls = []

    def second_call_interrupted(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs) if len(calls) == 1 else _disguised_interrupt()

    monkeypatch.setattr(workers, "run_episode", second_call_interrupted)
    out = tmp_path / "ev"
    with pytest.raises(KeyboardInterrupt):  # the library call alone, no CLI around it
        harness.evaluate(["generated:0:small"], "greedy", 3, 0, out_dir=out, progress=False)
    rows = read_episodes(out / "episodes.csv")
    assert [r["trial"] for r in rows] == ["0"] and rows[0]["termination"] != "error"

    # with no interrupt, the same failure is a recorded error row
    def plain_failure(*args, **kwargs):
        raise SystemError("x")

    monkeypatch.setattr(workers, "run_episode", plain_failure)
    harness.evaluate(["generated:0:small"], "greedy", 3, 0, out_dir=out, progress=False)
    rows = read_episodes(out / "episodes.csv")
    assert [r["termination"] for r in rows] == ["goal", "error", "error"]


def test_a_tour_failing_because_of_an_interrupt_is_not_recorded(tmp_path, monkeypatch) -> None:
    from frontier4d.evaluation import oracle

    monkeypatch.setattr(oracle, "oracle_tour", _disguised_interrupt)
    out = tmp_path / "or"
    with pytest.raises(KeyboardInterrupt):
        oracle.run_oracle(["generated:0:small"], 2, 0, out_dir=out, progress=False)
    assert oracle.read_oracle(out / oracle.ORACLE_CSV) == []


def test_the_cli_reports_an_interrupt_in_disguise_as_an_interrupt(tmp_path, monkeypatch, capsys) -> None:
    from frontier4d import cli

    monkeypatch.setattr("frontier4d.cli.evaluate.evaluate", _disguised_interrupt)
    args = ["evaluate", "--maps", "generated:0:small", "--policies", "greedy", "--trials", "1"]
    assert cli.main([*args, "--no-progress", "--out", str(tmp_path / "ev")]) == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == "frontier4d: interrupted"
