"""Per-map, per-policy statistics of ``episodes.csv`` (paper Sec. V-B: average, minimum and variance of
the path length at 95% explored), written as ``summary.csv`` and ``summary.md``.

Path statistics are over the successful episodes only (a failed episode has no path length at 95%);
``success_rate`` says how many that is. ``std_path_m`` / ``var_path_m`` are sample statistics
(``ddof = 1``), empty when fewer than two episodes succeeded.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from frontier4d.evaluation.compare import comparison_markdown, paired_comparison
from frontier4d.evaluation.records import (
    EPISODES_CSV,
    RUN_JSON,
    SUMMARY_CSV,
    SUMMARY_MD,
    EvaluationError,
    existing_folder,
    markdown_table,
    read_episodes,
    read_run_record,
)

SUMMARY_COLUMNS: tuple[str, ...] = (
    "map",
    "policy",
    "n",
    "n_success",
    "n_error",
    "success_rate",
    "mean_path_m",
    "min_path_m",
    "max_path_m",
    "std_path_m",
    "var_path_m",
    "mean_explored_ratio",
    "mean_decisions",
    "mean_wall_s",
)


@dataclass(frozen=True)
class SummaryRow:
    map: str
    policy: str
    n: int
    n_success: int
    n_error: int
    success_rate: float
    mean_path_m: float | None
    min_path_m: float | None
    max_path_m: float | None
    std_path_m: float | None
    var_path_m: float | None
    mean_explored_ratio: float
    mean_decisions: float
    mean_wall_s: float


def _float(s: str) -> float | None:
    return float(s) if s not in ("", None) else None


def summarize_rows(rows: list[dict[str, str]]) -> list[SummaryRow]:
    """Statistics per (map, policy), in first-appearance order of maps and policies."""
    groups: dict[tuple[str, str], list[dict[str, str]]] = {}
    map_order: list[str] = []
    policy_order: list[str] = []
    for r in rows:
        groups.setdefault((r["map"], r["policy"]), []).append(r)
        if r["map"] not in map_order:
            map_order.append(r["map"])
        if r["policy"] not in policy_order:
            policy_order.append(r["policy"])
    out = []
    for m in map_order:
        for p in policy_order:
            g = groups.get((m, p))
            if not g:
                continue
            success = [r for r in g if r["success"] == "1"]
            paths = np.array([float(r["path_length_m"]) for r in success], dtype=np.float64)
            n_ok = len(paths)
            out.append(
                SummaryRow(
                    map=m,
                    policy=p,
                    n=len(g),
                    n_success=n_ok,
                    n_error=sum(1 for r in g if r["error"]),
                    success_rate=n_ok / len(g),
                    mean_path_m=float(paths.mean()) if n_ok else None,
                    min_path_m=float(paths.min()) if n_ok else None,
                    max_path_m=float(paths.max()) if n_ok else None,
                    std_path_m=float(paths.std(ddof=1)) if n_ok >= 2 else None,
                    var_path_m=float(paths.var(ddof=1)) if n_ok >= 2 else None,
                    mean_explored_ratio=float(np.mean([_float(r["explored_ratio"]) or 0.0 for r in g])),
                    mean_decisions=float(np.mean([_float(r["decisions"]) or 0.0 for r in g])),
                    mean_wall_s=float(np.mean([_float(r["wall_s"]) or 0.0 for r in g])),
                )
            )
    return out


def _cell(v: object, digits: int = 4) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.{digits}f}"
    return str(v)


def summary_markdown(summary: list[SummaryRow]) -> str:
    """The summary as a Markdown table (path lengths in metres, 2 decimals)."""
    head = [
        "map",
        "policy",
        "n",
        "success",
        "mean path (m)",
        "min (m)",
        "max (m)",
        "std (m)",
        "var (m²)",
        "explored",
        "decisions",
        "s/episode",
    ]
    rows = [
        [
            s.map,
            s.policy,
            str(s.n),
            f"{s.n_success}/{s.n}" + (f" ({s.n_error} errors)" if s.n_error else ""),
            _cell(s.mean_path_m, 2),
            _cell(s.min_path_m, 2),
            _cell(s.max_path_m, 2),
            _cell(s.std_path_m, 2),
            _cell(s.var_path_m, 2),
            _cell(s.mean_explored_ratio, 3),
            _cell(s.mean_decisions, 1),
            _cell(s.mean_wall_s, 2),
        ]
        for s in summary
    ]
    return markdown_table(head, rows)


@dataclass(frozen=True)
class AcrossMapsRow:
    """One policy over every map of a run (the table under "Across maps" in ``summary.md``)."""

    policy: str
    n_maps: int
    n: int
    n_success: int
    mean_of_map_means_m: float | None
    """Mean over maps of the per-map mean path (maps where the policy succeeded at least once)."""
    ratio_to_reference: float | None
    """Mean over maps of (this policy's per-map mean path / the reference policy's), over the maps where
    both succeeded at least once; 1.0 for the reference itself."""
    n_ratio_maps: int
    lowest_mean_maps: int
    """Maps where this policy's mean path is the lowest of all policies with a mean there (ties count
    for each tied policy)."""


def across_maps(summary: list[SummaryRow], reference: str = "greedy") -> list[AcrossMapsRow]:
    """Per policy over all maps: successes, mean of per-map means, mean ratio to ``reference`` per map,
    and on how many maps it has the lowest mean path. Policies in first-appearance order."""
    by_map: dict[str, dict[str, SummaryRow]] = {}
    policies: list[str] = []
    for r in summary:
        by_map.setdefault(r.map, {})[r.policy] = r
        if r.policy not in policies:
            policies.append(r.policy)
    lowest = dict.fromkeys(policies, 0)
    for rows in by_map.values():
        means = {p: r.mean_path_m for p, r in rows.items() if r.mean_path_m is not None}
        if means:
            best = min(means.values())
            for p, m in means.items():
                if m <= best + 1e-9:
                    lowest[p] += 1
    out = []
    for p in policies:
        rows = [m[p] for m in by_map.values() if p in m]
        means = [r.mean_path_m for r in rows if r.mean_path_m is not None]
        ratios = [
            m[p].mean_path_m / m[reference].mean_path_m
            for m in by_map.values()
            if p in m
            and reference in m
            and m[p].mean_path_m is not None
            and m[reference].mean_path_m is not None
            and m[reference].mean_path_m > 0
        ]
        out.append(
            AcrossMapsRow(
                policy=p,
                n_maps=len(rows),
                n=sum(r.n for r in rows),
                n_success=sum(r.n_success for r in rows),
                mean_of_map_means_m=float(np.mean(means)) if means else None,
                ratio_to_reference=float(np.mean(ratios)) if ratios else None,
                n_ratio_maps=len(ratios),
                lowest_mean_maps=lowest[p],
            )
        )
    return out


def across_maps_markdown(rows: list[AcrossMapsRow], reference: str = "greedy") -> str:
    """:func:`across_maps` as a Markdown table."""
    head = [
        "policy",
        "maps",
        "success",
        "mean of map means (m)",
        f"mean ratio to {reference} (maps)",
        "lowest mean on",
    ]
    cells = [
        [
            r.policy,
            str(r.n_maps),
            f"{r.n_success}/{r.n}",
            _cell(r.mean_of_map_means_m, 2),
            "" if r.ratio_to_reference is None else f"{r.ratio_to_reference:.3f} ({r.n_ratio_maps})",
            f"{r.lowest_mean_maps} maps",
        ]
        for r in rows
    ]
    return markdown_table(head, cells)


# ---------------------------------------------------------------- which cells the explored ratio counts
EXPLORABLE_TEXT = {
    "reachable": "the reachable free cells (the start's free component: the paper's definition)",
    "observable": "the observable free cells (those the laser sees from a pose the robot can reach)",
    "nearby": "the nearby observable free cells (within two robot radii of a pose the robot can reach)",
}


def explored_goal_text(out_dir: str | Path) -> str:
    """What a success explored, as the run's ``run.json`` says: ``"95% of the reachable free cells (...)"``
    (``EnvConfig.explored_ratio_goal`` and ``SimConfig.explorable``; a run without the field used the
    paper's definition, the only one then). An unreadable ``run.json`` says so instead (the summary of
    the episodes does not need it)."""
    try:
        rec = read_run_record(Path(out_dir) / RUN_JSON, "the record of an evaluation run") or {}
    except EvaluationError:
        return "the run's goal ratio (its run.json is unreadable: which free cells it counted is unknown)"
    env = rec.get("env_config") if isinstance(rec.get("env_config"), dict) else {}
    sim = env.get("sim") if isinstance(env.get("sim"), dict) else {}
    goal = env.get("explored_ratio_goal", 0.95)
    kind = sim.get("explorable", "reachable")
    goal_s = f"{100 * goal:g}%" if isinstance(goal, (int, float)) else "the goal ratio"
    return f"{goal_s} of {EXPLORABLE_TEXT.get(kind, repr(kind))}"


def summarize(out_dir: str | Path) -> list[SummaryRow]:
    """Read ``out_dir/episodes.csv``, write ``summary.csv`` and ``summary.md`` there, return the rows."""
    out_dir = existing_folder(out_dir, "an evaluation folder holding episodes.csv")
    path = out_dir / EPISODES_CSV
    episodes = read_episodes(path)  # [] for a missing file
    if not episodes:
        raise EvaluationError(f"{path}: no episodes recorded (run `frontier4d evaluate` first)")
    summary = summarize_rows(episodes)
    with open(out_dir / SUMMARY_CSV, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(SUMMARY_COLUMNS)
        for s in summary:
            w.writerow(
                [
                    _cell(getattr(s, c), 6)
                    if isinstance(getattr(s, c), float) or getattr(s, c) is None
                    else getattr(s, c)
                    for c in SUMMARY_COLUMNS
                ]
            )
    title = (
        "# Evaluation summary\n\n"
        f"Path length (m) when {explored_goal_text(out_dir)} was explored, over successful episodes.\n\n"
    )
    text = title + summary_markdown(summary)
    if len({r.map for r in summary}) > 1:
        text += (
            "\n## Across maps\n\nPer policy over every map: the mean ratio to greedy averages, map by map, "
            "this policy's mean path over greedy's (maps where both reached 95% at least once).\n\n"
            + across_maps_markdown(across_maps(summary))
        )
    text += _paired_section(episodes, [r.policy for r in summary])
    (out_dir / SUMMARY_MD).write_text(text, encoding="utf-8")
    return summary


def _paired_section(episodes: list[dict[str, str]], policies: list[str], reference: str = "greedy") -> str:
    """``summary.md``'s table of every policy paired with ``reference`` start by start
    (:mod:`frontier4d.evaluation.compare`); empty without the reference or another policy."""
    others = [p for p in dict.fromkeys(policies) if p != reference]
    if reference not in policies or not others:
        return ""
    comps = [paired_comparison(episodes, p, reference) for p in others]
    return (
        f"\n## Paired with {reference}\n\nThe starts both finished only: per map, the ratio of the summed "
        f"paths; its mean over the maps (+- standard error) and the ratio of the totals "
        f"(`frontier4d compare DIR --policies ... --reference {reference}`).\n\n" + comparison_markdown(comps)
    )
