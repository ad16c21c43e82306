"""Resume audit of ``frontier4d evaluate`` and ``frontier4d oracle`` on the real environment: a run
killed outright (SIGKILL) or interrupted (SIGINT) mid-run, then run again into the same folder, ends with
exactly the rows, traces, summary and figures of a run never interrupted (``wall_s`` aside), whatever
the worker count.

What the other tests leave open: they interrupt the harness in-process on a fake environment
(``test_eval_harness``), cut a finished file by hand, or kill a run without resuming it
(``test_orphaned_workers``); the oracle is only resumed after it finished.
"""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from frontier4d.cli import main
from frontier4d.evaluation import read_episodes
from frontier4d.evaluation.oracle import ORACLE_CSV, read_oracle, run_oracle

MAPS = ["generated:0:small", "generated:1:small"]
EVAL_ARGS = ["--maps", *MAPS, "--policies", "greedy,random,stour", "--trials", "3", "--seed", "3"]
N_EPISODES = 2 * 3 * 3


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "frontier4d.cli", *args]


def _kill_after_rows(cmd: list[str], csv_path: Path, n_rows: int, sig: int) -> tuple[int, str, list[int]]:
    """Start ``cmd``, send ``sig`` once ``csv_path`` holds ``n_rows`` rows; (exit code, stderr, the pids of
    its worker processes seen before the signal)."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    workers: set[int] = set()
    try:
        deadline = time.monotonic() + 120
        while proc.poll() is None and time.monotonic() < deadline:
            workers |= set(_workers_of(proc.pid))
            if csv_path.exists() and csv_path.read_bytes().count(b"\n") - 1 >= n_rows:
                break
            time.sleep(0.01)
        workers |= set(_workers_of(proc.pid))
        os.kill(proc.pid, sig)
        if sig == signal.SIGKILL:  # not read: orphaned workers would hold the pipe open
            err = b""
            rc = proc.wait(timeout=60)
        else:
            _, err = proc.communicate(timeout=60)
            rc = proc.returncode
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
    return rc, err.decode(), sorted(workers)


def _workers_of(pid: int) -> list[int]:
    """The ``spawn``-ed worker processes whose parent is ``pid``."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            if ppid == pid and "spawn_main" in (d / "cmdline").read_text():
                out.append(int(d.name))
        except (OSError, IndexError, ValueError):
            continue
    return out


def _alive(pid: int) -> bool:
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _rows(path: Path, reader=read_episodes) -> dict[tuple, dict]:
    rows = reader(path)
    keys = [(r["map"], r.get("policy", ""), r["trial"]) for r in rows]
    assert len(set(keys)) == len(keys), "duplicate rows"
    assert (
        path.read_bytes().endswith(b"\n") and path.read_bytes().count(b"\n") == len(rows) + 1
    )  # nothing torn
    return {k: {c: v for c, v in r.items() if c != "wall_s"} for k, r in zip(keys, rows, strict=True)}


def _npz_folder(folder: Path) -> dict[str, dict[str, np.ndarray]]:
    out = {}
    for p in sorted(folder.glob("*.npz")):
        with np.load(p) as z:
            out[p.name] = {k: z[k] for k in z.files}
    return out


def _same_arrays(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(
        a[f].keys() == b[f].keys() and all(np.array_equal(a[f][k], b[f][k]) for k in a[f]) for f in a
    )


def _summary(out: Path) -> dict[tuple[str, str], dict[str, str]]:
    with open(out / "summary.csv", newline="") as f:
        return {
            (r["map"], r["policy"]): {k: v for k, v in r.items() if k != "mean_wall_s"}
            for r in csv.DictReader(f)
        }


pytestmark = pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc to list worker processes")


# -------------------------------------------------------------------------------------------- evaluate


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The run never interrupted, in this process, one worker."""
    out = tmp_path_factory.mktemp("eval") / "ref"
    assert main(["evaluate", *EVAL_ARGS, "--workers", "1", "--no-progress", "--out", str(out)]) == 0
    rows = read_episodes(out / "episodes.csv")
    assert len(rows) == N_EPISODES
    starts: dict[tuple, set] = {}
    for r in rows:  # every policy from the same start, noise and policy seed
        cells = ("start_x_m", "start_y_m", "start_theta_rad", "env_seed", "policy_seed")
        starts.setdefault((r["map"], r["trial"]), set()).add(tuple(r[c] for c in cells))
    assert len(starts) == 6 and all(len(s) == 1 for s in starts.values())
    return out


@pytest.mark.parametrize(
    ("sig", "workers"),
    [(signal.SIGKILL, "2"), (signal.SIGINT, "1")],
    ids=["sigkill-2-workers", "sigint-1-worker"],
)
def test_evaluate_interrupted_then_rerun_equals_the_uninterrupted_run(tmp_path, reference, sig, workers):
    out = tmp_path / "ev"
    cmd = _cli(
        "evaluate", *EVAL_ARGS, "--workers", workers, "--no-progress", "--no-figures", "--out", str(out)
    )
    rc, err, _ = _kill_after_rows(cmd, out / "episodes.csv", 3, sig)
    rows_then = read_episodes(out / "episodes.csv")
    assert 3 <= len(rows_then) < N_EPISODES, "the run was not stopped mid-run"
    if sig == signal.SIGINT:  # a clean stop: exit 130, one line, no torn row
        assert rc == 130 and err.strip().splitlines()[-1] == "frontier4d: interrupted", err
        assert (out / "episodes.csv").read_bytes().endswith(b"\n")
    else:
        assert rc == -signal.SIGKILL
    time.sleep(1.5)  # a SIGKILL-ed parent's workers notice within a second
    # the same command again (here in-process, with the report): resumes
    assert main(["evaluate", *EVAL_ARGS, "--workers", workers, "--no-progress", "--out", str(out)]) == 0
    assert _rows(out / "episodes.csv") == _rows(reference / "episodes.csv")
    assert _same_arrays(_npz_folder(out / "traces"), _npz_folder(reference / "traces"))
    assert not list((out / "traces").glob("*.tmp*"))
    assert _summary(out) == _summary(reference)
    figs = sorted(p.name for p in (out / "figures").iterdir())
    assert figs == sorted(p.name for p in (reference / "figures").iterdir()) and len(figs) == 5
    # evaluate-report rewrites the same summary
    assert main(["evaluate-report", str(out), "--no-figures"]) == 0
    assert _summary(out) == _summary(reference)


# ---------------------------------------------------------------------------------------------- oracle

ORACLE_TRIALS = 10


@pytest.fixture(scope="module")
def oracle_reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("oracle") / "ref"
    run_oracle(MAPS, ORACLE_TRIALS, 3, workers=1, out_dir=out, progress=False)
    return out


def test_oracle_killed_then_rerun_equals_the_uninterrupted_run(tmp_path, oracle_reference):
    """With --workers 2. A SIGKILL-ed oracle used to leave its two pool workers waiting for work
    forever (a ProcessPoolExecutor worker holds both ends of its task pipe, so it never sees the parent
    go); they now watch the parent, as the evaluation's workers do."""
    out = tmp_path / "or"
    args = ["--maps", *MAPS, "--trials", str(ORACLE_TRIALS), "--seed", "3", "--workers", "2"]
    cmd = _cli("oracle", *args, "--no-progress", "--out", str(out))
    rc, err, workers = _kill_after_rows(cmd, out / ORACLE_CSV, 2, signal.SIGKILL)
    try:
        assert 2 <= len(read_oracle(out / ORACLE_CSV)) < 2 * ORACLE_TRIALS, "not stopped mid-run"
        assert len(workers) == 2, workers
        assert rc == -signal.SIGKILL, err
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and any(_alive(p) for p in workers):
            time.sleep(0.25)
        assert not any(_alive(p) for p in workers), "the killed oracle's workers kept running"
    finally:
        for p in workers:
            if _alive(p):
                os.kill(p, signal.SIGKILL)
    run_oracle(MAPS, ORACLE_TRIALS, 3, workers=2, out_dir=out, progress=False)
    assert _rows(out / ORACLE_CSV, read_oracle) == _rows(oracle_reference / ORACLE_CSV, read_oracle)
    assert _same_arrays(_npz_folder(out / "tours"), _npz_folder(oracle_reference / "tours"))


# ------------------------------------------------------------------------------------------- reproduce

REPRODUCE = """
import sys
from frontier4d.evaluation.reproduce import MapSets, Plan, reproduce
sets = MapSets(houseexpo4=("generated:1:small", "generated:0:small"), test37=("generated:2:small",),
               scalability=("generated:3:small",), kth=("generated:4:small",), dungeon=("generated:5:small",))
reproduce(sys.argv[1], quick=True, map_sets=sets, policies=["greedy", "random"], workers=int(sys.argv[2]),
          plan=Plan(3, 1, 1, 1, (64,), 1, 1, trials_dungeon=1), progress=False)
"""


def _csv_rows(folder: Path) -> dict[str, list]:
    """Every seeded table under ``folder``, rows sorted, timings dropped. The ``mean`` of an
    ``oracle_ratio.csv`` row is rounded to 12 significant digits: it sums the ratios in the order of
    ``episodes.csv``, which is the order the episodes finished in, so another worker count or a resumed
    run may change its last bit (the episodes themselves are bit for bit the same)."""
    out = {}
    for p in sorted(folder.rglob("*.csv")):
        if p.parent.name == "scalability_timing":  # timings, not seeded results
            continue
        with open(p, newline="") as f:
            rows = []
            for r in csv.DictReader(f):
                if p.name == "oracle_ratio.csv":
                    r["mean"] = f"{float(r['mean']):.12g}"
                rows.append(tuple((k, v) for k, v in r.items() if k not in ("wall_s", "mean_wall_s")))
        out[str(p.relative_to(folder))] = sorted(rows)
    return out


@pytest.mark.slow
def test_reproduce_killed_mid_step_then_rerun_equals_the_uninterrupted_run(tmp_path):
    """``reproduce`` killed outright during its first evaluation step (two workers), then run again: every
    table of every step is the uninterrupted run's (row order and timings aside), and no file is missing
    or extra."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    ref, out = tmp_path / "ref", tmp_path / "k"
    subprocess.run([sys.executable, "-c", REPRODUCE, str(ref), "1"], env=env, check=True, capture_output=True)
    cmd = [sys.executable, "-c", REPRODUCE, str(out), "2"]
    rc, _, _ = _kill_after_rows(cmd, out / "houseexpo4" / "episodes.csv", 3, signal.SIGKILL)
    assert rc == -signal.SIGKILL and len(read_episodes(out / "houseexpo4" / "episodes.csv")) < 12
    time.sleep(1.5)
    subprocess.run(cmd, env=env, check=True, capture_output=True)
    assert _csv_rows(out) == _csv_rows(ref) and len(_csv_rows(ref)) == 20
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert files == sorted(str(p.relative_to(ref)) for p in ref.rglob("*") if p.is_file())
