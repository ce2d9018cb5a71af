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


def top_level_names(path: Path) -> set[str]:
    """What a module defines at its top level: functions, classes, assignments and imports."""
    names = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names |= {n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)}
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names |= {(a.asname or a.name).split(".")[0] for a in node.names}
        elif isinstance(node, (ast.If, ast.Try)):  # names defined either way
            names |= {
                n.id for n in ast.walk(node) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store)
            }
    return names


def test_every_name_imported_from_a_module_of_the_packages_is_defined_there():
    """A renamed or removed name fails here, not in a rarely run command (a bench, a script)."""
    known = modules()
    importers = [
        *known.values(),
        *SRC.glob("*/test/*.py"),
        *SRC.parent.glob("tests/*.py"),
        *SRC.parent.glob("scripts/*.py"),
    ]
    defined = {m: top_level_names(p) for m, p in known.items()}
    missing = []
    for path in importers:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module in defined and node.level == 0:
                for alias in node.names:
                    if alias.name not in defined[node.module] and f"{node.module}.{alias.name}" not in known:
                        missing.append(f"{path.relative_to(SRC.parent)}: {node.module}.{alias.name}")
    assert not missing, missing
