"""``frontier4d compare``: paired ratios by hand, start checks, and runs of the harness paired."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import eval_fakes  # noqa: F401  (puts the fakes' module on the path for the harness' workers)
import pytest
from eval_fakes import BACKEND

from frontier4d.cli import main
from frontier4d.evaluation import evaluate
from frontier4d.evaluation.compare import paired_comparison, read_rows
from frontier4d.evaluation.records import COLUMNS, EvaluationError


def _row(map_name: str, policy: str, trial: int, path: float | None, start_x: float = 1.0) -> dict[str, str]:
    row = dict.fromkeys(COLUMNS, "")
    row.update(
        map=map_name,
        policy=policy,
        trial=str(trial),
        seed="7",
        start_x_m=repr(start_x + trial),
        start_y_m="2.0",
        start_theta_rad="0.5",
        success="0" if path is None else "1",
        path_length_m="" if path is None else repr(path),
    )
    return row


def _write(path: Path, rows: list[dict[str, str]]) -> Path:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    return path


ROWS = [
    # map m1: a is 10% shorter on both starts; map m2: a is 20% longer on the one start both finished
    _row("m1", "a", 0, 9.0),
    _row("m1", "b", 0, 10.0),
    _row("m1", "a", 1, 18.0),
    _row("m1", "b", 1, 20.0),
    _row("m2", "a", 0, 12.0),
    _row("m2", "b", 0, 10.0),
    _row("m2", "a", 1, None),  # only b finished this start
    _row("m2", "b", 1, 30.0),
    _row("m2", "a", 2, 5.0),  # b has no row for this start
]


def test_paired_ratios_by_hand() -> None:
    c = paired_comparison(ROWS, "a", "b")
    assert [m.map for m in c.maps] == ["m1", "m2"]
    m1, m2 = c.maps
    assert (m1.n_starts, m1.n_pairs, m1.shorter, m1.longer) == (2, 2, 2, 0)
    assert m1.ratio == pytest.approx(27.0 / 30.0)
    assert (m2.n_starts, m2.n_pairs, m2.shorter, m2.longer) == (2, 1, 0, 1)
    assert m2.ratio == pytest.approx(1.2)
    assert c.mean_ratio == pytest.approx((0.9 + 1.2) / 2)
    # sample standard deviation over the two maps' ratios, over sqrt(2)
    assert c.se_ratio == pytest.approx(math.sqrt(((0.9 - 1.05) ** 2 + (1.2 - 1.05) ** 2) / 1) / math.sqrt(2))
    assert c.total_ratio == pytest.approx((27.0 + 12.0) / (30.0 + 10.0))
    assert (c.n_maps, c.maps_shorter, c.n_pairs, c.n_starts) == (2, 1, 3, 4)
    assert (c.starts_shorter, c.starts_longer, c.policy_only, c.reference_only) == (2, 1, 0, 1)
    # the other way round
    r = paired_comparison(ROWS, "b", "a")
    assert r.maps[1].ratio == pytest.approx(1 / 1.2) and (r.policy_only, r.reference_only) == (1, 0)


def test_a_map_without_pairs_has_no_ratio() -> None:
    rows = [_row("m1", "a", 0, None), _row("m1", "b", 0, 4.0)]
    c = paired_comparison(rows, "a", "b")
    assert c.maps[0].ratio is None and c.mean_ratio is None and c.se_ratio is None and c.total_ratio is None
    assert c.n_maps == 0 and c.reference_only == 1


def test_different_starts_are_an_error() -> None:
    other = [_row("m1", "b", 0, 10.0, start_x=3.0)]
    with pytest.raises(EvaluationError, match=r"map m1 trial 0: a .* different poses"):
        paired_comparison(ROWS, "a", "b", other, "mine.csv", "theirs.csv")


def test_rows_from_a_run_folder_or_file(tmp_path: Path) -> None:
    f = _write(tmp_path / "episodes.csv", ROWS)
    want = paired_comparison(ROWS, "a", "b")
    assert paired_comparison(tmp_path, "a", "b") == want
    assert paired_comparison(str(f), "a", "b", reference_rows=tmp_path) == want
    with pytest.raises(EvaluationError, match=f"{tmp_path}: no rows of policy 'c'"):
        paired_comparison(tmp_path, "c", "b")
    with pytest.raises(EvaluationError, match="rows must be a run folder, an episodes.csv path or a list"):
        paired_comparison(42, "a", "b")
    other = [_row("m9", "b", 0, 10.0)]
    with pytest.raises(EvaluationError, match="share no start .* a ran on m1, m2; b on m9"):
        paired_comparison(ROWS, "a", "b", other)


def test_a_missing_policy_names_the_present_ones() -> None:
    with pytest.raises(EvaluationError, match=r"no rows of policy 'c' \(it has a, b\)"):
        paired_comparison(ROWS, "c", "b")


def test_cli_table_json_and_per_map(tmp_path: Path, capsys) -> None:
    f = _write(tmp_path / "episodes.csv", ROWS)
    assert main(["compare", str(tmp_path), "--policies", "a", "--reference", "b", "--per-map"]) == 0
    out = capsys.readouterr().out
    assert "| a | b | 2 | 3 of 4 | 1.050 (+- 0.150) | 0.975 | 1 of 2 | 2 / 1 | 0 / 1 |" in out
    assert "| m2 | 1 of 2 | 1.200 | 0 / 1 |" in out
    assert main(["compare", str(f), "--policies", "a,b", "--reference", "b", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [d["policy"] for d in data] == ["a", "b"] and data[1]["mean_ratio"] == 1.0
    assert data[0]["maps"][0]["ratio"] == pytest.approx(0.9)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--policies", "a"], "neither an episodes CSV nor a folder"),
        (["--policies", ","], "no policy given"),
    ],
)
def test_cli_errors_are_one_line(tmp_path: Path, capsys, args: list[str], needle: str) -> None:
    rc = main(["compare", str(tmp_path / "none"), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and err[0].startswith("frontier4d: error:") and needle in err[0]


def test_empty_file_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(EvaluationError, match="no episode rows"):
        read_rows(_write(tmp_path / "e.csv", []))


def test_two_runs_of_one_seed_pair_exactly(tmp_path: Path) -> None:
    # the harness' seeded starts make two runs' rows pair start by start; a different seed is refused
    def run(out: Path, seed: int) -> Path:
        maps, policies = ["ok:1", "ok:2"], ["rand", "first"]
        return evaluate(maps, policies, 3, seed, out_dir=out, progress=False, backend=BACKEND)

    a, b = run(tmp_path / "a", 5), run(tmp_path / "b", 5)
    same = paired_comparison(read_rows(a), "rand", "rand", read_rows(b))
    assert same.mean_ratio == 1.0 and same.n_pairs == 6
    assert (same.starts_shorter, same.starts_longer) == (0, 0)
    vs = paired_comparison(read_rows(a), "rand", "first")
    assert vs.n_starts == 6
    with pytest.raises(EvaluationError, match="different poses"):
        paired_comparison(read_rows(a), "rand", "rand", read_rows(run(tmp_path / "c", 6)))


def test_summary_pairs_every_policy_with_the_reference() -> None:
    from frontier4d.evaluation.summary import _paired_section

    text = _paired_section(ROWS, ["a", "b"], reference="b")
    assert "## Paired with b" in text and "| a | b | 2 | 3 of 4 | 1.050 (+- 0.150) |" in text
    assert _paired_section(ROWS, ["a"], reference="b") == ""  # no reference rows: no section
    assert _paired_section(ROWS, ["b"], reference="b") == ""  # nothing to pair with it
