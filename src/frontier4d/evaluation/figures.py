"""``make_figures(out_dir)``: the paper's evaluation figures from a run folder (drawing in
:mod:`frontier4d.viz.eval`; this module only gathers the data)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

from frontier4d.errors import Frontier4DWarning
from frontier4d.evaluation.records import (
    EPISODES_CSV,
    FIGURES_DIR,
    RUN_JSON,
    EvaluationError,
    load_map_grid,
    load_trace,
    read_episodes,
    safe_name,
    trace_path,
)
from frontier4d.viz.eval import plot_explored_curves, plot_path_boxplot, plot_trajectories


def recorded_goal(out_dir: str | Path) -> float:
    """The explored-ratio goal ``out_dir/run.json`` records (0.95 without one); an unreadable record
    is an EvaluationError."""
    run_json = Path(out_dir) / RUN_JSON
    if not run_json.exists():
        return 0.95
    try:
        run = json.loads(run_json.read_text(encoding="utf-8"))
        return float(run["env_config"]["explored_ratio_goal"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        why = f"{type(exc).__name__}: {exc}"
        raise EvaluationError(f"{run_json}: unreadable run record ({why})") from None


def make_figures(out_dir: str | Path) -> list[Path]:
    """Write ``out_dir/figures/``: ``path_length_boxplot.png`` (every map), and per map
    ``trajectories_<map>.png`` and ``explored_ratio_<map>.png`` for the lowest trial that has a trace
    for every policy (all policies start from the same pose there). Returns the files written."""
    out_dir = Path(out_dir)
    rows = read_episodes(out_dir / EPISODES_CSV)
    if not rows:
        raise EvaluationError(
            f"{out_dir / EPISODES_CSV}: no episodes recorded (run `frontier4d evaluate` first)"
        )

    goal = recorded_goal(out_dir)
    maps: list[str] = []
    policies: list[str] = []
    for r in rows:
        if r["map"] not in maps:
            maps.append(r["map"])
        if r["policy"] not in policies:
            policies.append(r["policy"])
    paths: dict[str, dict[str, list[float]]] = {m: {} for m in maps}
    totals: dict[str, dict[str, list[int]]] = {m: {} for m in maps}
    for r in rows:
        paths[r["map"]].setdefault(r["policy"], [])
        t = totals[r["map"]].setdefault(r["policy"], [0, 0])
        t[0] += r["success"] == "1"
        t[1] += 1
        if r["success"] == "1":
            paths[r["map"]][r["policy"]].append(float(r["path_length_m"]))
    ordered = {m: {p: paths[m][p] for p in policies if p in paths[m]} for m in maps}
    rates = {m: {p: s / n for p, (s, n) in totals[m].items()} for m in maps}
    fig_dir = out_dir / FIGURES_DIR
    written = [plot_path_boxplot(ordered, fig_dir / "path_length_boxplot.png", success_rates=rates)]

    for m in maps:
        trials = sorted({int(r["trial"]) for r in rows if r["map"] == m})
        pols = [p for p in policies if p in paths[m]]
        chosen, traces = None, {}
        for t in trials:  # the first trial with a readable trace of every policy
            if all(trace_path(out_dir, m, p, t).exists() for p in pols):
                try:
                    traces = {p: load_trace(trace_path(out_dir, m, p, t)) for p in pols}
                except EvaluationError as exc:  # a damaged trace costs its figures, not the report
                    warnings.warn(f"{exc}; its figures are skipped", Frontier4DWarning, stacklevel=2)
                    continue
                chosen = t
                break
        if chosen is None:
            continue
        try:
            grid = load_map_grid(out_dir, m)
        except EvaluationError as exc:
            warnings.warn(f"{exc}; the trajectory figure is skipped", Frontier4DWarning, stacklevel=2)
            grid = None
        if grid is not None:
            written.append(
                plot_trajectories(
                    grid[0],
                    grid[1],
                    traces,
                    fig_dir / f"trajectories_{safe_name(m)}.png",
                    title=f"{m}, trial {chosen}",
                )
            )
        written.append(
            plot_explored_curves(
                {p: tr["explored_curve"] for p, tr in traces.items()},
                fig_dir / f"explored_ratio_{safe_name(m)}.png",
                goal=goal,
                title=f"{m}, trial {chosen}",
            )
        )
    return written
