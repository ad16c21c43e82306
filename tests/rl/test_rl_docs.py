"""The recipes of docs/rl.md run as written (slow: about a minute each; skipped without the rl extra)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.rl, pytest.mark.slow]

DOC = Path(__file__).resolve().parents[2] / "docs" / "rl.md"
BLOCKS = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)


def test_the_page_has_its_recipes() -> None:
    assert len(BLOCKS) == 5


@pytest.mark.timeout(600)
@pytest.mark.parametrize("i", range(len(BLOCKS)))
def test_recipe_runs(i: int, tmp_path: Path) -> None:
    for module in ("stable_baselines3", "sb3_contrib", "torchrl"):
        pytest.importorskip(module, reason="needs the rl extra: pip install 'frontier4d[rl]'")
    out = subprocess.run(
        [sys.executable, "-c", BLOCKS[i]], capture_output=True, text=True, timeout=590, cwd=tmp_path
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip()
