"""The README says what the code does: its tables render, its numbers and commands are the code's."""

from __future__ import annotations

import contextlib
import io
import json
import re
import sys
import types
from pathlib import Path
from unittest import mock

import pytest
from conftest import ROOT, compose

from fuzzytorch.training import run, to_config
from fuzzytorch.training.loop import default_select_positions
from fuzzytorch.training.memory import estimate_memory

README = (ROOT / "README.md").read_text()
SEPARATOR = re.compile(r"^\|(\s*:?-{3,}:?\s*\|)+$")


def _section(heading: str) -> str:
    start = README.index(f"\n{heading}\n")
    end = README.find("\n## ", start + 1)
    return README[start:end if end > 0 else None]


def _blocks(text: str, language: str) -> list[str]:
    return re.findall(rf"^ *```{language}\n(.*?)^ *```", text, flags=re.S | re.M)


def test_every_table_has_a_header_and_a_separator_row():
    lines = README.splitlines()
    tables, i = 0, 0
    while i < len(lines):
        if lines[i].startswith("|") and (i == 0 or not lines[i - 1].startswith("|")):
            rows = [line for line in lines[i:] if line.startswith("|")]
            rows = rows[: next((k for k, line in enumerate(lines[i:]) if not line.startswith("|")), len(rows))]
            assert len(rows) >= 2 and SEPARATOR.match(rows[1]), f"README line {i + 1}: {lines[i]}"
            columns = rows[0].count("|")
            assert all(r.count("|") == columns for r in rows if "\\|" not in r), f"README line {i + 1}"
            tables += 1
            i += len(rows)
        else:
            i += 1
    assert tables >= 9


def test_the_number_of_selection_starts_is_the_codes():
    assert len(default_select_positions(8, 10.0)) == 16
    assert "on 16 of the training starts" in README and "on 8 of the training starts" not in README


def test_shell_arguments_with_brackets_are_quoted():
    """zsh expands an unquoted [...] as a glob: `python train.py eval.positions=[[-6,7],[2,4]]` fails there."""
    for block in _blocks(README, "bash"):
        for line in block.splitlines():
            tokens = re.findall(r"'[^']*'|\"[^\"]*\"|\S+", line.split("  #")[0])
            assert all(t[0] in "'\"" for t in tokens if "[" in t), line


def test_the_results_json_example_has_the_keys_a_run_writes(tmp_path):
    example = json.loads(_blocks(_section("### What a run writes (in Hydra's run directory)"), "json")[0]
                         .replace("\n  ", "\n"))
    results = run(compose(["method=classical"]), tmp_path)
    assert set(example) == set(results)
    assert {"status", "completed_episodes", "compile_time_s"} <= set(example)
    assert example["status"] in ("finished", "paused", "interrupted", "diverged")


def test_the_memory_refusal_quoted_is_the_codes():
    cfg = to_config(compose(["learners=1048576"]))
    need = estimate_memory(cfg)
    assert f"needs\nabout {need / 2**30:.1f} GiB ({need / cfg.learners / 1024:.0f} KiB per learner)" in README


def test_the_notebook_runner_is_in_the_dev_extra():
    dev = re.search(r"^dev = \[(.*?)^\]", (ROOT / "pyproject.toml").read_text(), flags=re.S | re.M).group(1)
    assert '"nbclient>=' in dev and "jupyter execute notebooks/reproduce_paper.ipynb" in README


def test_the_fuzzy_layers_example_prints_what_the_readme_shows():
    section = _section("## Fuzzy layers in your own model")
    code, shown = _blocks(section, "python")[0], _blocks(section, "text")[0]
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(code, "README.md", "exec"), {"__name__": "readme"})
    number = r"-?\d+\.\d+(?:e[-+]\d+)?"
    got, expected = printed.getvalue().splitlines(), shown.splitlines()
    assert [re.sub(number, "#", line) for line in got] == [re.sub(number, "#", line) for line in expected]
    for line_got, line_expected in zip(got, expected, strict=True):
        for a, b in zip(re.findall(number, line_got), re.findall(number, line_expected), strict=True):
            assert float(a) == pytest.approx(float(b), rel=0.1, abs=2e-3), (line_got, line_expected)
    mse = float(re.search(r"mean squared error (\S+)", got[0]).group(1))
    assert mse < 0.01 * float(re.search(r"variance of the target (\S+)\)", got[0]).group(1))  # it learned


def test_the_readme_names_no_missing_file():
    for path in re.findall(r"`((?:tests|fuzzytorch|benchmarks|notebooks|docs)/[\w/.]+\.\w+)`", README):
        assert (ROOT / path).exists() or (ROOT / Path(path).parent).exists(), path


def test_the_own_agent_example_trains_through_the_engine():
    """The README's agent, a few episodes eagerly (the compiled path of such an agent: tests/test_engine.py)."""
    code = _blocks(_section("## Your own agent, at the engine's speed"), "python")[0]
    code = code.replace("episodes=200,", "episodes=3,").replace("compile=True", "compile=False")
    module = types.ModuleType("readme_agent_example")  # @dataclass looks its module up in sys.modules
    printed = io.StringIO()
    with mock.patch.dict(sys.modules, {module.__name__: module}), contextlib.redirect_stdout(printed):
        exec(compile(code, "README.md", "exec"), module.__dict__)
    steps, _, compiled = printed.getvalue().partition(" learner-steps; compiled: ")
    assert int(steps) > 8 * 3 * 10 and compiled.strip() == "False"
