"""``frontier4d demo``: one episode drawn and summarised, for a frontier policy and for the local-view CNN."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from frontier4d import cli


@pytest.mark.parametrize("policy", ["greedy", "cnn"])
def test_demo_writes_the_figure_and_the_summary(tmp_path: Path, capsys, policy: str) -> None:
    # cnn acts on its own environment (LocalExplore-v0), as in `frontier4d evaluate`
    out = tmp_path / policy
    assert cli.main(["demo", "--map", "generated:0:small", "--policy", policy, "--out", str(out)]) == 0
    summary = json.loads((out / "episode.json").read_text())
    assert summary["policy"] == policy and summary["explored_ratio"] >= 0.95
    assert summary["path_at_95_m"] > 0 and (out / "exploration.png").stat().st_size > 0
    assert json.loads(capsys.readouterr().out.splitlines()[0]) == summary
