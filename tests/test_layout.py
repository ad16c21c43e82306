"""The house stays clean: no import cycle between frontier4d's modules (imports inside functions
included), and no private (``_name``) name imported from another module."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PKG = SRC / "frontier4d"


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PKG.rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(module: str, path: Path) -> list[tuple[str, str, int]]:
    """(imported module, imported name or "", line) of every frontier4d import, at any depth."""
    is_package = path.name == "__init__.py"
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(a.name, "", node.lineno) for a in node.names if a.name.split(".")[0] == "frontier4d"]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolve against this module's package
                pkg = module.split(".") if is_package else module.split(".")[:-1]
                pkg = pkg[: len(pkg) - node.level + 1]
                base = ".".join(pkg + ([base] if base else []))
            if base.split(".")[0] != "frontier4d":
                continue
            for a in node.names:
                sub = f"{base}.{a.name}"
                if sub in MODULES:  # `from package import submodule`
                    out.append((sub, "", node.lineno))
                else:
                    out.append((base, a.name, node.lineno))
    return out


def _graph() -> dict[str, set[str]]:
    """module -> the modules importing it runs: the imported module (a package of the importer's own too:
    ``from frontier4d.evaluation import x`` inside it runs that ``__init__``) and every package above it that
    is not one of the importer's own (importing ``a.b.c`` runs ``a/__init__`` and ``a/b/__init__``; the
    importer's own packages have run before it)."""
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for module, path in MODULES.items():
        own = {".".join(module.split(".")[:k]) for k in range(1, module.count(".") + 2)}
        for target, _, _ in _imports(module, path):
            if target in MODULES and target != module:  # named: an edge even to its own package
                graph[module].add(target)
            parts = target.split(".")
            for k in range(1, len(parts)):  # run on the way: packages above, not its own
                dep = ".".join(parts[:k])
                if dep in MODULES and dep not in own:
                    graph[module].add(dep)
    return graph


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                return stack[stack.index(d) :] + [d]
            if d not in state:
                found = visit(d)
                if found:
                    return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state:
            found = visit(m)
            if found:
                return found
    return None


def test_the_module_import_graph_is_acyclic() -> None:
    cycle = _find_cycle(_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert _find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _find_cycle({"a": {"b"}, "b": set()}) is None


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _private_module_attributes(module: str, path: Path) -> list[tuple[str, str, int]]:
    """(module, name, line) of every ``alias._name`` where ``alias`` is an imported frontier4d module."""
    tree = ast.parse(path.read_text(), str(path))
    aliases = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "frontier4d":
            for a in node.names:
                if f"{node.module}.{a.name}" in MODULES:
                    aliases[a.asname or a.name] = f"{node.module}.{a.name}"
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name in MODULES and a.asname:
                    aliases[a.asname] = a.name
    return [
        (aliases[n.value.id], n.attr, n.lineno)
        for n in ast.walk(tree)
        if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id in aliases
    ]


def test_no_private_name_is_used_from_another_module() -> None:
    bad = [
        f"{path.relative_to(SRC)}:{line}: {name} of {target}"
        for module, path in MODULES.items()
        for target, name, line in _imports(module, path) + _private_module_attributes(module, path)
        if _private(name) and target != module
    ]
    assert not bad, "private names used across modules:\n" + "\n".join(bad)


@pytest.mark.parametrize("package", ["agents", "eval"])
def test_the_old_packages_are_gone(package: str) -> None:
    assert not list((PKG / package).glob("*.py"))  # a stale __pycache__ of an old checkout aside
