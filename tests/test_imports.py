"""The house's layers: no import cycle between fuzzytorch's modules (agents never import training, a package's
modules never import the package that re-exports them), and no module over 500 lines among those split by concern."""

from __future__ import annotations

import ast
from pathlib import Path

from conftest import ROOT

PACKAGE = ROOT / "fuzzytorch"


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> the fuzzytorch modules its import statements run (module level and inside functions; not under
    ``if TYPE_CHECKING``): the imported module and the packages above it that are not being imported already."""
    modules = _modules()
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, path in modules.items():
        parts = module.split(".")
        running = {module, *(".".join(parts[:i]) for i in range(1, len(parts)))}

        def add(target: str, module: str = module, running: set = running) -> None:
            if target not in modules:
                return
            pieces = target.split(".")
            for i in range(1, len(pieces) + 1):
                name = ".".join(pieces[:i])
                if name != module and (name == target or name not in running):
                    graph[module].add(name)

        def visit(node: ast.AST, add=add) -> None:
            if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
                for child in node.orelse:
                    visit(child)
                return
            if isinstance(node, ast.Import):
                for alias in node.names:
                    add(alias.name)
            elif isinstance(node, ast.ImportFrom) and node.module:
                for alias in node.names:
                    full = f"{node.module}.{alias.name}"
                    add(full if full in graph else node.module)
            for child in ast.iter_child_nodes(node):
                visit(child)

        visit(ast.parse(path.read_text()))
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return found


def test_no_import_cycles():
    assert cycles(import_graph()) == []


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_agents_never_import_training_and_the_file_format_knows_no_configuration():
    graph = import_graph()
    for module, targets in graph.items():
        if module.startswith("fuzzytorch.agents"):
            assert not any(t.startswith("fuzzytorch.training") for t in targets), module
    assert not any(t.startswith("fuzzytorch.training.config") for t in graph["fuzzytorch.training.checkpoint"])


def test_the_run_modules_are_split_by_concern():
    for name in ("run", "rundir", "memory", "progress", "results", "command", "config", "checkpoint", "restore"):
        lines = len((PACKAGE / "training" / f"{name}.py").read_text().splitlines())
        assert lines <= 500, (name, lines)
