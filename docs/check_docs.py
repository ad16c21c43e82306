"""Check that the commands in the user docs parse, and optionally that the README's Python example runs.

Usage, from the repository root: ``.venv/bin/python docs/check_docs.py [--run-python] [FILE.md ...]``
(default: README.md and the reference pages of :data:`PAGES`).

Every ``frontier4d ...`` line of a fenced code block (continued by a trailing backslash) and every inline
```frontier4d ...``` span with arguments is parsed by the real command-line parser (nothing runs).
Placeholders in angle brackets (``<the four maps>``) and ``MAP...`` stand for one map argument; a
trailing ``# comment`` and a ``> file`` redirection are dropped; spans that are a command's name only or a
usage synopsis (``[--option]``) are skipped. Every dotted ``frontier4d.module.name`` in the text and
every ``from frontier4d... import ...`` of a code block must resolve (import and attribute lookup).
``--run-python`` also runs the README's ``python`` code block in a temporary folder. Exit status 1 when
anything fails.
"""

import importlib
import re
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGES = tuple(sorted(p.name for p in (ROOT / "docs").glob("*.md")))
"""Every page of docs/."""


def _synopsis(command: str) -> bool:
    """A usage line rather than a command: ``[--option]``, ``a|b`` alternatives, ``COMMAND``."""
    return "[" in command or "COMMAND" in command or re.search(r"\w\|\w", command) is not None


def _parser():
    try:
        from frontier4d.cli import build_parser
    except ImportError:  # the cli package's entry module
        from frontier4d.cli.main import build_parser
    return build_parser()


def _argv(command: str) -> list[str]:
    c = command.split(" #")[0].split(" > ")[0]
    c = re.sub(r"^FRONTIER4D_DATA=\S+ ", "", c)
    c = re.sub(r"<[^>]+>", "M", c).replace("MAP...", "M").replace("...", "")
    return shlex.split(c)[1:]


def block_commands(text: str) -> list[str]:
    out, inblock, buf = [], False, ""
    for raw in text.splitlines():
        if raw.startswith("```"):
            inblock, buf = not inblock, ""
            continue
        if not inblock:
            continue
        if buf:
            buf += " " + raw.strip()
        elif re.match(r"^\s*(FRONTIER4D_DATA=\S+ )?frontier4d ", raw):
            buf = raw.strip()
        else:
            continue
        if buf.endswith("\\"):
            buf = buf[:-1]
            continue
        if not _synopsis(buf):
            out.append(buf)
        buf = ""
    return out


def inline_commands(text: str) -> list[str]:
    text = re.sub(r"```.*?```", "", text, flags=re.S).replace("\n", " ")
    spans = [re.sub(r"\s+", " ", s) for s in re.findall(r"`(frontier4d [^`]+)`", text)]
    return [s for s in spans if not _synopsis(s) and len(_argv(s)) >= 2 and _argv(s)[-1] != "S"]


def check_commands(paths: list[Path]) -> int:
    bad = n = 0
    for path in paths:
        text = path.read_text(encoding="utf-8")
        for cmd in block_commands(text) + inline_commands(text):
            n += 1
            try:
                _parser().parse_args(_argv(cmd))
            except SystemExit as exc:
                if exc.code:
                    bad += 1
                    print(f"FAIL {path.relative_to(ROOT)}: {cmd}", file=sys.stderr)
    print(f"check_docs: {n} commands parsed, {bad} failed")
    return bad


def _resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for name in parts[i:]:
                obj = getattr(obj, name)
        except AttributeError:
            return False
        return True
    return False


def check_names(paths: list[Path]) -> int:
    bad = n = 0
    for path in paths:
        text = path.read_text(encoding="utf-8")
        names = set(re.findall(r"\b(frontier4d(?:\.[A-Za-z_]\w*)+)", text))
        for mod, what in re.findall(r"^\s*from (frontier4d[\w.]*) import ([\w, ]+)", text, flags=re.M):
            names.update(f"{mod}.{w.strip()}" for w in what.split(","))
        for name in sorted(names):
            n += 1
            if not _resolves(name):
                bad += 1
                print(f"FAIL {path.relative_to(ROOT)}: {name} does not resolve", file=sys.stderr)
    print(f"check_docs: {n} frontier4d names resolved, {bad} failed")
    return bad


def run_readme_python() -> int:
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(encoding="utf-8"), flags=re.S)
    with tempfile.TemporaryDirectory() as tmp:
        for code in blocks:
            done = subprocess.run([sys.executable, "-c", code], cwd=tmp, capture_output=True, text=True)
            print(done.stdout, end="")
            if done.returncode:
                print(f"FAIL README.md python block:\n{done.stderr[-3000:]}", file=sys.stderr)
                return 1
    print(f"check_docs: {len(blocks)} README python block(s) ran")
    return 0


def main(argv: list[str]) -> int:
    run_python = "--run-python" in argv
    files = [Path(a).resolve() for a in argv if a != "--run-python"]
    files = files or [ROOT / "README.md", *(ROOT / "docs" / p for p in PAGES)]
    bad = check_commands(files) + check_names(files)
    if run_python:
        bad += run_readme_python()
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
