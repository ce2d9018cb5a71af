"""The house reads top-down: no import cycle between modules, and each package imports only the
packages colcon.meta says it depends on (the contract at the bottom, the bring-up on top)."""

from __future__ import annotations

import ast
import json
from pathlib import Path

SRC = Path(__file__).resolve().parent.parent / "src"


def modules() -> dict[str, Path]:
    """Every module of the packages' code (not their tests, setup files or launch files)."""
    found = {}
    for path in SRC.glob("*/*/**/*.py"):
        package_dir, *inner = path.relative_to(SRC).parts[1:]
        if package_dir in ("test", "launch") or not inner:
            continue
        found[".".join([package_dir, *inner])[: -len(".py")].removesuffix(".__init__")] = path
    return found


def imports(path: Path, known: dict[str, Path]) -> set[str]:
    """The modules of `known` that `path` imports, wherever in the file (lazy imports too)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" for a in node.names]
            out |= {n for n in names if n in known} or ({node.module} & set(known))
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names} & set(known)
    return out


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while (w := stack.pop()) != v:
                component.append(w)
            if component:
                found.append(sorted([v, *component]))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_no_module_imports_one_that_imports_it_back():
    known = modules()
    graph = {m: imports(p, known) - {m} for m, p in known.items()}
    assert cycles(graph) == []


def test_the_cycle_check_sees_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_each_package_imports_only_what_colcon_meta_says_it_depends_on():
    meta = json.loads((SRC.parent / "colcon.meta").read_text())["names"]
    known = modules()
    wrong = []
    for module, path in known.items():
        package = module.split(".")[0]
        allowed = {package, *meta[package].get("dependencies", [])}
        wrong += [f"{module} imports {m}" for m in imports(path, known) if m.split(".")[0] not in allowed]
    assert wrong == []
