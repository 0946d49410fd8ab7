"""The import graph of mecanum_sim and controllers: no cycles, and controllers never imports mecanum_sim.

Every ``import`` statement counts, also those inside functions: a lazy import
hides a cycle from the interpreter at start-up but not from the design.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mecanum_sim", "controllers")


def _modules() -> dict[str, Path]:
    """Dotted module name -> source file, for every module of the two packages."""
    modules = {}
    for package in PACKAGES:
        for file in sorted((ROOT / package).rglob("*.py")):
            parts = list(file.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join(parts)] = file
    return modules


def _resolve(module: str, level: int, importer: str, is_package: bool) -> str:
    """The absolute name of ``from <level dots><module> import ...`` written in ``importer``."""
    if not level:
        return module
    base = importer.split(".")
    base = base[: len(base) - level + (1 if is_package else 0)]
    return ".".join(base + ([module] if module else []))


def _imports(name: str, file: Path, modules: dict[str, Path]) -> set[str]:
    """The project modules that ``name`` imports (a ``from X import y`` counts as X.y when that is a module)."""
    found = set()
    for node in ast.walk(ast.parse(file.read_text(encoding="utf-8"), filename=str(file))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(node.module or "", node.level, name, file.name == "__init__.py")
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base for alias in node.names]
        else:
            continue
        found.update(t for t in targets if t in modules and t != name)
    return found


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(name, file, modules) for name, file in modules.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle (as a path that returns to its start) per strongly connected component with more than one module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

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
                components.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return [_path_through(graph, component) for component in components]


def _path_through(graph: dict[str, set[str]], component: list[str]) -> list[str]:
    """The shortest cycle from the first module of ``component`` back to it (breadth-first)."""
    start, members = component[0], set(component)
    previous: dict[str, str | None] = {start: None}
    frontier = [start]
    while frontier:
        following = []
        for v in frontier:
            for w in sorted(graph[v] & members):
                if w == start:
                    path = [v]
                    while previous[path[-1]] is not None:
                        path.append(previous[path[-1]])
                    return [*reversed(path), start]
                if w not in previous:
                    previous[w] = v
                    following.append(w)
        frontier = following
    raise AssertionError(f"a strongly connected component without a cycle through {start}")


def test_the_graph_sees_both_packages():
    graph = _graph()
    assert "mecanum_sim.cli" in graph and "controllers" in graph
    assert "mecanum_sim.errors" in graph["mecanum_sim.io.files"]


def test_no_import_cycles():
    cycles = _cycles(_graph())
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_controllers_never_import_mecanum_sim():
    bad = {
        m: sorted(t for t in targets if t.split(".")[0] == "mecanum_sim")
        for m, targets in _graph().items()
        if m.split(".")[0] == "controllers"
    }
    assert not {m: t for m, t in bad.items() if t}


@pytest.mark.parametrize(
    "graph, expected",
    [
        ({"a": {"b"}, "b": {"a"}}, [["a", "b", "a"]]),
        ({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}, [["a", "b", "c", "a"]]),
        ({"a": {"b"}, "b": set()}, []),
    ],
)
def test_cycle_finder(graph, expected):
    assert _cycles(graph) == expected


#: The layers from the bottom up: a module may import its own layer and the ones below it, never one above.
#: ``mecanum_sim.errors`` and ``mecanum_sim.registry`` are the core; the package root is the public surface.
LAYERS = ("controllers", "core", "physics", "sensing", "io", "task", "runs", "training", "cli")


def _layer(module: str) -> str:
    parts = module.split(".")
    if parts[0] == "controllers":
        return "controllers"
    if len(parts) > 1 and parts[1] in LAYERS:
        return parts[1]
    return "core"


def test_layers_import_only_downwards():
    graph = _graph()
    rank = {name: i for i, name in enumerate(LAYERS)}
    upward = sorted(
        f"{m} ({_layer(m)}) -> {t} ({_layer(t)})"
        for m, targets in graph.items()
        for t in targets
        if t != "mecanum_sim" and m not in ("mecanum_sim", "mecanum_sim.__main__") and rank[_layer(t)] > rank[_layer(m)]
    )
    assert not upward, "imports up the layer order " + " < ".join(LAYERS) + ":\n" + "\n".join(upward)


def test_every_folder_is_a_layer():
    folders = {p.name for p in (ROOT / "mecanum_sim").iterdir() if p.is_dir() and (p / "__init__.py").is_file()}
    assert folders <= set(LAYERS), f"add {sorted(folders - set(LAYERS))} to LAYERS"
