"""docs/architecture.md names what exists (every path, every module of the package, each equation's function), and
the layering it states holds where a test can see it (the engine and the tick know the protocol only)."""

from __future__ import annotations

import ast
import importlib
import re

from conftest import ROOT

from fuzzytorch.agents import METHODS

DOC = (ROOT / "docs" / "architecture.md").read_text()
PATH = re.compile(r"`((?:fuzzytorch|tests|benchmarks|conf|docs|scripts)/[\w/.]*|train\.py)`")


def _section(heading: str) -> str:
    start = DOC.index(f"\n## {heading}\n")
    end = DOC.find("\n## ", start + 1)
    return DOC[start:end if end > 0 else None]


def test_every_path_the_architecture_names_exists():
    paths = PATH.findall(DOC)
    assert len(paths) > 50
    missing = [p for p in paths if not (ROOT / p).exists()]
    assert missing == []


def test_the_package_map_names_every_module():
    mapped = _section("The package map")
    named = set(PATH.findall(mapped)) | {f"fuzzytorch/report/{m}" for m in re.findall(r"`(\w+\.py)`", mapped)}
    modules = {p.relative_to(ROOT).as_posix() for p in (ROOT / "fuzzytorch").rglob("*.py")}
    unnamed = sorted(m for m in modules - named if not m.endswith(("__init__.py", "__main__.py")))
    assert unnamed == []


def test_each_equation_row_names_functions_that_exist_where_it_says():
    rows = [line for line in _section("Where each equation lives").splitlines() if line.startswith("| (")]
    assert len(rows) >= 15
    for row in rows:
        cell = row.split("|")[3]
        modules = [importlib.import_module(p[:-3].replace("/", ".")) for p in PATH.findall(cell)]
        names = [n for n in re.findall(r"`([A-Za-z_][\w.]*)`", cell) if "/" not in n]
        assert modules and names, row
        for name in names:
            def found(module, name=name):
                obj = module
                for part in name.split("."):
                    obj = getattr(obj, part, None)
                return obj is not None
            assert any(found(m) for m in modules), (name, row)


def test_the_engine_imports_no_agent_and_names_no_method():
    """The engine and the tick know the protocol only: no agent class, no method name, no type check."""
    for name in ("engine.py", "tick.py"):
        source = (ROOT / "fuzzytorch" / "training" / name).read_text()
        tree = ast.parse(source)
        imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                    for alias in node.names}
        assert imported.isdisjoint({"QLFISAgent", "DaiAgent", "QLearningAgent", "ClassicalAgent"}), name
        # No type check decides anything: isinstance only for tensors, type() only to name one in a message.
        calls = [node for node in ast.walk(tree) if isinstance(node, ast.Call)]
        assert all(ast.unparse(c.args[1]) == "Tensor" for c in calls if getattr(c.func, "id", "") == "isinstance")
        named = {id(node.value) for node in ast.walk(tree)
                 if isinstance(node, ast.Attribute) and node.attr == "__name__"}
        assert all(id(c) in named for c in calls if getattr(c.func, "id", "") == "type"), name
        for method in METHODS:
            assert f'"{method}"' not in source, (name, method)
