"""No import circles among pinftc's modules, lazy (function-level) imports included.

The graph is built from the source (AST) of every module, so an import hidden inside a
function to dodge a circle counts like one at the top. Only imports of optional heavy
third-party packages are lazy by design, and those are not pinftc modules. No circle is
allowed, not even for now: a module must not import one that imports it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pinftc

PACKAGE_DIR = Path(pinftc.__file__).parent


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE_DIR.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE_DIR.rglob("*.py"))}


def import_graph() -> dict[str, set[str]]:
    """``{module: pinftc modules it imports}``, from every import statement at any depth.

    ``from a import b`` names the module ``a.b`` when that is a module, else ``a``.
    Imports of anything outside pinftc (numpy, or the optional matplotlib, mujoco, dask,
    optuna, pandas imported lazily) are not edges of this graph.
    """
    modules = _modules()
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package[: len(package) - (node.level - 1)]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                targets = [
                    f"{source}.{alias.name}" if f"{source}.{alias.name}" in modules else source
                    for alias in node.names
                ]
            graph[name].update(t for t in targets if t in modules and t != name)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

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
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def test_the_graph_sees_lazy_and_relative_imports() -> None:
    graph = import_graph()
    # report imports paper at the top; plants imports its MuJoCo plant inside a function.
    assert "pinftc.paper" in graph["pinftc.report"]
    assert "pinftc.plants.mujoco" in graph["pinftc.plants"]
    assert "pinftc.limits" in graph["pinftc.scenario"]


def test_cycle_finder_finds_a_planted_circle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(graph) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_circles_among_pinftc_modules() -> None:
    found = cycles(import_graph())
    assert not found, "import circles among pinftc modules: " + "; ".join(
        " <-> ".join(c) for c in found
    )
