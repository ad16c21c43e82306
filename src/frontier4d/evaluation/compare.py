"""Paired comparison of policies over the same seeded starts (``frontier4d compare``).

``summary.md``'s ratio to greedy divides per-map means, each over the episodes that policy finished, so
two policies' means may cover different starts. A paired comparison uses only the starts both finished:
the same map, trial and start pose (which the run seed fixes, :mod:`frontier4d.evaluation.seeding`). Per map
its ratio is the sum of the policy's paths over those starts divided by the reference's sum; the
comparison gives the mean of these ratios over the maps, with its standard error (sample standard
deviation over the maps / sqrt(maps)), the ratio of the totals over all maps, and on how many maps and
starts the policy was shorter. The reference rows may come from another ``episodes.csv`` (an earlier
run, an older commit's rows), as long as the starts are the same; a start whose poses differ is an
error, not a silent mismatch.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from frontier4d.evaluation.records import EPISODES_CSV, EvaluationError, markdown_table, read_episodes

START_COLUMNS: tuple[str, ...] = ("seed", "start_x_m", "start_y_m", "start_theta_rad")
"""Columns that must agree for two rows of one (map, trial) to be the same start."""


@dataclass(frozen=True)
class PairedMap:
    """One map of a :class:`PairedComparison`."""

    map: str
    n_starts: int
    """Starts (trials) with a row of both policies."""
    n_pairs: int
    """Of those, the starts both policies finished (reached the explored-ratio goal)."""
    path_m: float
    """The policy's summed path over the pairs."""
    reference_path_m: float
    ratio: float | None
    """``path_m / reference_path_m``; None without pairs."""
    shorter: int
    """Pairs where the policy's path is shorter than the reference's."""
    longer: int


@dataclass(frozen=True)
class PairedComparison:
    """``policy`` against ``reference`` over the starts both finished (see the module docstring)."""

    policy: str
    reference: str
    maps: tuple[PairedMap, ...]
    n_maps: int
    """Maps with at least one pair (the maps of ``mean_ratio``)."""
    mean_ratio: float | None
    se_ratio: float | None
    """Standard error of ``mean_ratio`` (None below two maps)."""
    total_ratio: float | None
    maps_shorter: int
    n_pairs: int
    n_starts: int
    starts_shorter: int
    starts_longer: int
    policy_only: int
    """Starts only the policy finished."""
    reference_only: int


def _success(row: dict[str, str]) -> bool:
    return row["success"] == "1" and row["path_length_m"] != ""


def _by_start(rows: list[dict[str, str]], policy: str, where: str) -> dict[tuple[str, int], dict[str, str]]:
    out = {(r["map"], int(r["trial"])): r for r in rows if r["policy"] == policy}
    if not out:
        present = sorted({r["policy"] for r in rows})
        have = ", ".join(present) or "none"
        raise EvaluationError(f"{where}: no rows of policy {policy!r} (it has {have})")
    return out


def _rows_of(rows: Any, where: str | None) -> tuple[list[dict[str, str]], str | None]:
    """(rows, where): a run folder or an ``episodes.csv`` path is read (and names the source)."""
    if isinstance(rows, (str, os.PathLike)):
        return read_rows(rows), str(rows)
    if not isinstance(rows, (list, tuple)) or not all(isinstance(r, dict) for r in rows):
        raise EvaluationError(
            "rows must be a run folder, an episodes.csv path or a list of its rows (read_episodes), "
            f"got {type(rows).__name__}"
        )
    return list(rows), where


def paired_comparison(
    rows: list[dict[str, str]] | str | os.PathLike,
    policy: str,
    reference: str,
    reference_rows: list[dict[str, str]] | str | os.PathLike | None = None,
    where: str = "episodes",
    reference_where: str | None = None,
) -> PairedComparison:
    """Compare ``policy``'s rows with ``reference``'s, start by start.

    ``rows`` / ``reference_rows`` are ``episodes.csv`` rows
    (:func:`~frontier4d.evaluation.records.read_episodes`),
    or a run folder or ``episodes.csv`` path to read them from; the reference's come from ``rows`` unless
    ``reference_rows`` is given. ``where`` / ``reference_where`` name their sources in errors (a path
    names itself). Raises :class:`EvaluationError` when a policy has
    no rows, or when the two rows of one map and trial start from different poses (different run seeds).
    """
    rows, where = _rows_of(rows, where)
    if reference_rows is not None:
        reference_rows, reference_where = _rows_of(reference_rows, reference_where or where)
    ref_source = reference_where or where
    mine = _by_start(rows, policy, where)
    theirs = _by_start(rows if reference_rows is None else reference_rows, reference, ref_source)
    common = sorted(set(mine) & set(theirs))
    if not common:
        mine_maps = ", ".join(sorted({m for m, _ in mine}))
        their_maps = ", ".join(sorted({m for m, _ in theirs}))
        raise EvaluationError(
            f"{policy} ({where}) and {reference} ({ref_source}) share no start (map and trial): "
            f"{policy} ran on {mine_maps}; {reference} on {their_maps}"
        )
    per_map: dict[str, list[tuple[dict[str, str], dict[str, str]]]] = {}
    for key in common:
        a, b = mine[key], theirs[key]
        if any(a[c] != b[c] for c in START_COLUMNS):
            raise EvaluationError(
                f"map {key[0]} trial {key[1]}: {policy} ({where}) and {reference} ({ref_source}) start from "
                f"different poses (seed {a['seed']} against {b['seed']}); compare runs of the same --seed"
            )
        per_map.setdefault(key[0], []).append((a, b))
    maps = []
    policy_only = reference_only = 0
    for name, pairs in per_map.items():
        finished = [(a, b) for a, b in pairs if _success(a) and _success(b)]
        both = [(float(a["path_length_m"]), float(b["path_length_m"])) for a, b in finished]
        policy_only += sum(_success(a) and not _success(b) for a, b in pairs)
        reference_only += sum(_success(b) and not _success(a) for a, b in pairs)
        mine_m = sum(p for p, _ in both)
        ref_m = sum(q for _, q in both)
        maps.append(
            PairedMap(
                map=name,
                n_starts=len(pairs),
                n_pairs=len(both),
                path_m=mine_m,
                reference_path_m=ref_m,
                ratio=mine_m / ref_m if both and ref_m > 0 else None,
                shorter=sum(p < q for p, q in both),
                longer=sum(p > q for p, q in both),
            )
        )
    ratios = [m.ratio for m in maps if m.ratio is not None]
    mean = sum(ratios) / len(ratios) if ratios else None
    se = None
    if len(ratios) >= 2:
        var = sum((r - mean) ** 2 for r in ratios) / (len(ratios) - 1)
        se = math.sqrt(var / len(ratios))
    total_ref = sum(m.reference_path_m for m in maps)
    return PairedComparison(
        policy=policy,
        reference=reference,
        maps=tuple(maps),
        n_maps=len(ratios),
        mean_ratio=mean,
        se_ratio=se,
        total_ratio=sum(m.path_m for m in maps) / total_ref if total_ref > 0 else None,
        maps_shorter=sum(r < 1.0 for r in ratios),
        n_pairs=sum(m.n_pairs for m in maps),
        n_starts=sum(m.n_starts for m in maps),
        starts_shorter=sum(m.shorter for m in maps),
        starts_longer=sum(m.longer for m in maps),
        policy_only=policy_only,
        reference_only=reference_only,
    )


def episodes_file(path: str | Path) -> Path:
    """``path`` itself when it is a file, else ``path/episodes.csv``; EvaluationError when neither exists."""
    p = Path(path)
    f = p / EPISODES_CSV if p.is_dir() else p
    if not f.is_file():
        raise EvaluationError(f"{p}: neither an episodes CSV nor a folder holding {EPISODES_CSV}")
    return f


def read_rows(path: str | Path) -> list[dict[str, str]]:
    """The rows of :func:`episodes_file`'s file; EvaluationError when it holds none."""
    f = episodes_file(path)
    rows = read_episodes(f)
    if not rows:
        raise EvaluationError(f"{f}: no episode rows")
    return rows


def _num(v: float | None, digits: int = 3) -> str:
    return "" if v is None else f"{v:.{digits}f}"


def comparison_markdown(comparisons: list[PairedComparison]) -> str:
    """The comparisons as one Markdown table (one row per compared policy)."""
    head = [
        "policy",
        "reference",
        "maps",
        "paired starts",
        "mean ratio per map (+- se)",
        "ratio of totals",
        "shorter on (maps)",
        "shorter / longer (starts)",
        "finished by one only (policy / reference)",
    ]
    rows = []
    for c in comparisons:
        se = "" if c.se_ratio is None else f" (+- {c.se_ratio:.3f})"
        rows.append(
            [
                c.policy,
                c.reference,
                str(c.n_maps),
                f"{c.n_pairs} of {c.n_starts}",
                _num(c.mean_ratio) + se,
                _num(c.total_ratio),
                f"{c.maps_shorter} of {c.n_maps}",
                f"{c.starts_shorter} / {c.starts_longer}",
                f"{c.policy_only} / {c.reference_only}",
            ]
        )
    return markdown_table(head, rows)


def per_map_markdown(c: PairedComparison) -> str:
    """``c``'s maps as a Markdown table: paired starts, ratio, starts shorter / longer."""
    rows = [
        [m.map, f"{m.n_pairs} of {m.n_starts}", _num(m.ratio), f"{m.shorter} / {m.longer}"] for m in c.maps
    ]
    return markdown_table(["map", "paired starts", "ratio", "shorter / longer"], rows)


def comparison_json(comparisons: list[PairedComparison]) -> str:
    """The comparisons as a JSON list (every field, the per-map rows included)."""
    return json.dumps([asdict(c) for c in comparisons], indent=2) + "\n"
