"""Learning-curve figure of a training run (reads the run's ``metrics.jsonl``)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from frontier4d.errors import Frontier4DWarning  # noqa: E402


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _records(path: str | Path, ok) -> list[dict]:
    """The JSON-object lines of ``path`` that ``ok`` accepts; the others (a torn or hand-edited line, NUL
    bytes, a foreign record) are skipped with one Frontier4DWarning naming the file and how many."""
    recs, damaged = [], 0
    for line in Path(path).read_text(errors="replace").splitlines():
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except ValueError:
            rec = None
        if isinstance(rec, dict) and ok(rec):
            recs.append(rec)
        else:
            damaged += 1
    if damaged:
        msg = f"{path}: skipped {damaged} damaged line(s) in the learning curve"
        warnings.warn(msg, Frontier4DWarning, stacklevel=3)
    return recs


def _metrics_ok(rec: dict) -> bool:
    if rec.get("kind") == "train":
        return _number(rec.get("step"))
    return _number(rec.get("step")) and _number(rec.get("return"))


def read_metrics(path: str | Path) -> tuple[list[dict], list[dict]]:
    """(train records, episode records) of a ``metrics.jsonl`` file (damaged lines skipped, with a
    warning)."""
    train, episodes = [], []
    for rec in _records(path, _metrics_ok):
        (train if rec.get("kind") == "train" else episodes).append(rec)
    return train, episodes


def _smooth(values: list[float], window: int) -> list[float]:
    out, acc = [], []
    for v in values:
        acc.append(v)
        if len(acc) > window:
            acc.pop(0)
        out.append(sum(acc) / len(acc))
    return out


def plot_learning_curve(metrics_path: str | Path, out_path: str | Path, window: int = 20) -> Path:
    """Four panels against environment steps: episode return, episode path length and explored ratio
    (raw and a ``window``-episode running mean), TD loss, and mean Q / epsilon. Returns ``out_path``."""
    train, eps = read_metrics(metrics_path)
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), constrained_layout=True)
    ax = axes[0, 0]
    xs = [e["step"] for e in eps]
    ret = [e["return"] for e in eps]
    ax.plot(xs, ret, ".", alpha=0.3, color="C0")
    ax.plot(xs, _smooth(ret, window), color="C0")
    ax.set(title="episode return", xlabel="env step")
    ax = axes[0, 1]
    pl = [(e["step"], e["path_length_m"]) for e in eps if _number(e.get("path_length_m"))]
    if pl:
        ax.plot([p[0] for p in pl], _smooth([p[1] for p in pl], window), color="C1", label="path length (m)")
    ax.set(title="episode path length / explored ratio", xlabel="env step", ylabel="m")
    er = [(e["step"], e["explored_ratio"]) for e in eps if _number(e.get("explored_ratio"))]
    if er:
        ax2 = ax.twinx()
        ax2.plot([p[0] for p in er], _smooth([p[1] for p in er], window), color="C2")
        ax2.set_ylabel("explored ratio", color="C2")
    ax = axes[1, 0]
    lo = [(t["step"], t["loss"]) for t in train if _number(t.get("loss"))]
    if lo:
        ax.plot([p[0] for p in lo], [p[1] for p in lo], color="C3")
        ax.set_yscale("log")
    ax.set(title="TD loss", xlabel="env step")
    ax = axes[1, 1]
    mq = [(t["step"], t["mean_q"]) for t in train if _number(t.get("mean_q"))]
    if mq:
        ax.plot([p[0] for p in mq], [p[1] for p in mq], color="C4", label="mean Q")
    ax.set(title="mean Q(X, f) and epsilon", xlabel="env step")
    ep = [(t["step"], t["epsilon"]) for t in train if _number(t.get("epsilon"))]
    if ep:
        ax3 = ax.twinx()
        ax3.plot([p[0] for p in ep], [p[1] for p in ep], color="0.5", ls="--")
        ax3.set_ylabel("epsilon")
    out = Path(out_path)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def _imitation_ok(rec: dict) -> bool:
    paths = rec.get("episode_path_at_goal_m")
    return (
        _number(rec.get("iteration"))
        and all(rec.get(k) is None or _number(rec.get(k)) for k in ("agreement_before", "loss"))
        and isinstance(paths, list)
        and all(p is None or _number(p) for p in paths)
    )


def plot_imitation_curve(metrics_path: str | Path, out_path: str | Path) -> Path:
    """Per DAgger iteration of an imitation run (``frontier4d imitate``): the net's agreement with the
    teacher on the iteration's new states before training on them, the training loss, and the mean path
    at 95% of the iteration's episodes (a mix of teacher and net, by beta)."""
    recs = _records(metrics_path, _imitation_ok)
    it = [r["iteration"] for r in recs]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))

    def values(key: str) -> list[float]:
        return [float("nan") if r.get(key) is None else r[key] for r in recs]

    axes[0].plot(it, values("agreement_before"), "o-")
    axes[0].set_ylabel("agreement with the teacher")
    axes[1].plot(it, values("loss"), "o-", color="tab:red")
    axes[1].set_ylabel("cross-entropy loss")
    paths = [[p for p in r["episode_path_at_goal_m"] if p is not None] for r in recs]
    axes[2].plot(it, [sum(p) / len(p) if p else float("nan") for p in paths], "o-", color="tab:green")
    axes[2].set_ylabel("mean path at 95% (m)")
    for ax in axes:
        ax.set_xlabel("DAgger iteration")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    out = Path(out_path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
