"""The data side of the rollout teacher's collections (:mod:`frontier4d.learning.rollout_teacher`): their
CSV columns, reading their streamed rows, the teacher's picks and departures, the paired summary, and
joining the labelled states of one or more collections into a DAgger ``dataset.npz``."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from frontier4d.errors import ConfigError
from frontier4d.evaluation.records import read_stream_csv
from frontier4d.learning.dagger import Dataset

EPISODE_COLUMNS = (
    "episode",
    "seed",
    "map",
    "teacher_path_m",
    "base_path_m",
    "ratio",
    "decisions",
    "rollouts",
    "base_predicted_m",
)
TIMING_COLUMNS = ("episode", "cpu_s", "wall_s", "base_cpu_s")


def episode_name(e: int) -> str:
    """The file stem of episode ``e`` of a collection (``episodes/NNNNN.npz``)."""
    return f"{e:05d}"


def stream_rows(path: Path, columns: tuple[str, ...], repair: bool = False) -> list[dict[str, str]]:
    """The complete rows of a CSV the job streamed (:func:`~frontier4d.evaluation.records.read_stream_csv`:
    a torn last line dropped, and with ``repair`` cut off the file so appending continues cleanly)."""
    return read_stream_csv(path, columns, repair=repair, kind="a rollout collection's CSV")


def merge_datasets(
    folders: str | Path | Sequence[str | Path],
    dest: str | Path,
    departures_times: int = 1,
    soft_tau_m: float = 0.0,
) -> int:
    """Join the labelled states of every episode the ``episodes.csv`` of each of ``folders`` records
    (in that order) into one DAgger ``dataset.npz`` at ``dest`` (for ``frontier4d imitate --set
    init_dataset=DEST``); returns the states written. ``departures_times > 1`` writes each state where the
    teacher departed from the base policy that many times (oversampling the states that carry its gain).
    ``soft_tau_m > 0`` labels each state with a distribution over its rolled candidates instead of the
    teacher's pick, ``p_i ~ exp(-(T_i - min T) / soft_tau_m)`` from their rollout totals ``T_i`` (m):
    how much shorter each one finished, not only which one won."""
    if isinstance(departures_times, bool) or not isinstance(departures_times, int) or departures_times < 1:
        raise ConfigError(f"departures_times must be an integer >= 1, got {departures_times!r}")
    if not (isinstance(soft_tau_m, int | float) and math.isfinite(soft_tau_m) and soft_tau_m >= 0):
        raise ConfigError(f"soft_tau_m must be a finite number >= 0, got {soft_tau_m!r}")
    folders = [Path(folders)] if isinstance(folders, str | Path) else [Path(f) for f in folders]
    ds = Dataset()
    for folder in folders:
        done = len(stream_rows(folder / "episodes.csv", EPISODE_COLUMNS))
        if done == 0:
            raise ConfigError(f"{folder} holds no collected episode (episodes.csv)")
        for e in range(done):
            part = Dataset.load(folder / "episodes" / f"{episode_name(e)}.npz")
            spans = rollout_spans(folder / "episodes" / f"{episode_name(e)}_rollouts.npz")
            picks = [_pick(totals) for _, totals in spans]
            if soft_tau_m > 0:
                part.soft, part.allowed = _soft_labels(spans, part, soft_tau_m)
            for i, pick in enumerate(picks):
                for _ in range(departures_times if pick > 0 else 1):
                    for name in ("points", "n_frontier", "labels", "soft", "allowed"):
                        getattr(ds, name).append(getattr(part, name)[i])
    dest = Path(dest)
    if not dest.parent.is_dir():
        raise ConfigError(f"cannot write {dest}: the folder {dest.parent} does not exist")
    ds.save(dest)
    return len(ds)


def _soft_labels(
    spans: list[tuple[np.ndarray, np.ndarray]], part: Dataset, tau_m: float
) -> tuple[list[tuple[np.ndarray, np.ndarray]], list[np.ndarray]]:
    """Per state of ``part``: (compact rows, probabilities) over its candidates with a finite rollout
    total (``spans``: :func:`rollout_spans`; the teacher's pick alone when fewer than two have one), and
    its allowed rows with them."""
    soft, allowed = [], []
    for (rows, t), label, ok in zip(spans, part.labels, part.allowed, strict=True):
        keep = np.isfinite(t)
        if keep.sum() < 2:
            soft.append((np.array([label]), np.array([1.0])))
            allowed.append(ok)
            continue
        w = np.exp(-(t[keep] - t[keep].min()) / tau_m)
        uniq, inv = np.unique(rows[keep], return_inverse=True)  # two candidates may share a cloud row
        p = np.bincount(inv, weights=w, minlength=len(uniq))
        soft.append((uniq.astype(np.int64), p / p.sum()))
        ok = np.array(ok, dtype=bool)
        ok[uniq] = True
        allowed.append(ok)
    return soft, allowed


def rollout_spans(path: str | Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per decision of one episode's ``NNNNN_rollouts.npz``: its candidates' compact labels and their
    rollout totals (m; ``inf`` abandoned, ``nan`` not rolled)."""
    with np.load(path, allow_pickle=False) as z:
        lengths, cand, totals = z["lengths"], z["candidates"], z["totals_m"]
    off = np.concatenate([[0], np.cumsum(lengths)])
    return [(cand[a:b], totals[a:b]) for a, b in zip(off[:-1], off[1:], strict=True)]


def _pick(totals: np.ndarray) -> int:
    """The candidate the teacher drove to: the least total, ties to the earlier (0: the base's choice)."""
    return int(np.argmin(np.nan_to_num(totals, nan=math.inf)))


def teacher_picks(path: str | Path) -> list[int]:
    """Per decision of one episode's ``NNNNN_rollouts.npz``, the index of the candidate the teacher drove
    to (0: the base policy's choice)."""
    return [_pick(totals) for _, totals in rollout_spans(path)]


def departures(path: str | Path) -> tuple[int, int]:
    """(decisions where the teacher drove elsewhere than the base policy, decisions) of one episode's
    ``NNNNN_rollouts.npz``: the states whose labels carry the teacher's gain."""
    picks = teacher_picks(path)
    return sum(p > 0 for p in picks), len(picks)


def summarize(folder: str | Path) -> dict[str, float]:
    """Mean teacher / base path ratio over the episodes where both reached the goal, its standard error,
    the episodes counted, the mean CPU seconds per episode and the fraction of decisions where the teacher
    departed from the base."""
    folder = Path(folder)
    rows = stream_rows(folder / "episodes.csv", EPISODE_COLUMNS)
    if not rows:
        raise ConfigError(f"{folder} holds no collected episode (episodes.csv)")
    ratios = np.array([float(r["ratio"]) for r in rows if r["ratio"]], dtype=np.float64)
    cpu = np.array(
        [float(r["cpu_s"]) for r in stream_rows(folder / "timings.csv", TIMING_COLUMNS) if r["cpu_s"]]
    )
    dep = [departures(folder / "episodes" / f"{episode_name(int(r['episode']))}_rollouts.npz") for r in rows]
    n = len(ratios)
    return {
        "episodes": float(len(rows)),
        "paired": float(n),
        "mean_ratio": float(ratios.mean()) if n else math.nan,
        "se": float(ratios.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan,
        "cpu_s_per_episode": float(cpu.mean()) if cpu.size else math.nan,
        "departure_fraction": sum(d for d, _ in dep) / max(1, sum(t for _, t in dep)),
    }
