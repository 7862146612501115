"""The tree's architecture, read from its source: rooms of a size a reader can hold, no
import cycle (counting the imports inside functions too), layers that never import upward,
and no function longer than a screen or two."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("harpy_control", "sim", "viz")
#: Where no function may exceed :data:`MAX_FUNCTION_LINES` (all but the tests).
CODE = (*PACKAGES, "bench", "tools", "examples")
MAX_MODULES = 12
MAX_FUNCTION_LINES = 80


def _modules() -> dict[str, Path]:
    """Every module of the three packages by dotted name (a package by its own name)."""
    out = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _imported(name: str, path: Path, node: ast.Import | ast.ImportFrom, known) -> list[str]:
    """The project's modules an import statement names (a name imported from a package is
    the package's submodule where one has that name, else the package)."""
    if isinstance(node, ast.Import):
        targets = [alias.name for alias in node.names]
    else:
        base = node.module or ""
        if node.level:
            package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
            package = package[: len(package) - node.level + 1]
            base = ".".join([*package, base] if base else package)
        targets = [
            f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base
            for alias in node.names
        ]
    out = []
    for target in targets:
        while target and target not in known:
            target = target.rpartition(".")[0]
        if target and target != name:
            out.append(target)
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> the project's modules it imports, anywhere in its body (functions too)."""
    known = _modules()
    graph: dict[str, set[str]] = {name: set() for name in known}
    for name, path in known.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                graph[name].update(_imported(name, path, node, known))
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_import_graph_has_no_cycle() -> None:
    graph = import_graph()
    assert len(graph) > 80 and graph["sim.loop.simulator"]  # it read the tree
    assert cycles(graph) == []


def test_the_cycle_check_finds_a_cycle() -> None:
    """The check itself: a cycle of three modules, and one through a function's import."""
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert cycles(graph) == [["a", "b", "c"]]
    known = {"p": ROOT, "p.m": ROOT, "p.n": ROOT}
    tree = ast.parse("def f():\n    from p import n\n    from . import m\n")
    nodes = [n for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert _imported("p.x", ROOT / "x.py", nodes[0], known) == ["p.n"]
    assert _imported("p.x", ROOT / "x.py", nodes[1], known) == ["p.m"]


def test_layers_never_import_upward() -> None:
    """``harpy_control`` imports neither ``sim`` nor ``viz``; ``viz`` never imports ``sim``
    (it reads records); ``sim`` imports ``viz`` only in its command line (lazily)."""
    graph = import_graph()
    for name, targets in graph.items():
        top = {t.split(".")[0] for t in targets}
        if name.startswith("harpy_control"):
            assert top <= {"harpy_control"}, name
        elif name.startswith("viz"):
            assert "sim" not in top, name
        elif name.startswith("sim") and name not in ("sim.cli", "sim.scenario.options"):
            assert "viz" not in top, name


@pytest.mark.parametrize("package", PACKAGES)
def test_no_package_folder_holds_more_than_twelve_modules(package: str) -> None:
    folders = [p for p in (ROOT / package).rglob("*") if p.is_dir() and p.name != "__pycache__"]
    for folder in [ROOT / package, *folders]:
        modules = sorted(p.name for p in folder.glob("*.py"))
        if modules:
            assert len(modules) <= MAX_MODULES, (folder, modules)
            assert "__init__.py" in modules, folder


def _long_functions(limit: int) -> list[tuple[int, str]]:
    out = []
    for top in CODE:
        for path in sorted((ROOT / top).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    lines = node.end_lineno - node.lineno + 1
                    if lines > limit:
                        out.append((lines, f"{path.relative_to(ROOT)}:{node.lineno} {node.name}"))
    return sorted(out, reverse=True)


def test_no_function_outside_the_tests_is_over_80_lines() -> None:
    assert _long_functions(MAX_FUNCTION_LINES) == []
    assert _long_functions(40)  # it reads the functions: some are over 40 lines
