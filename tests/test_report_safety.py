"""The report of a crafted or damaged sweep: names from files are data, links are never written through, every
bad run or checkpoint is listed and skipped while the rest is reported."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from conftest import compose

from fuzzytorch.report import main, write_report
from fuzzytorch.training import run

TINY = ["learners=2", "train.episodes=2", "game.max_steps=100", "eval.every=1", "train.progress=false"]


@pytest.fixture(scope="module")
def tiny_sweep(tmp_path_factory) -> Path:
    """A finished classical run and a finished two-learner QLFIS run of case 1."""
    root = tmp_path_factory.mktemp("tiny_sweep")
    run(compose(["method=classical"]), root / "classical")
    run(compose(["method=qlfis", *TINY]), root / "qlfis")
    return root


def _copy(sweep: Path, tmp_path: Path) -> Path:
    target = tmp_path / "sweep"
    shutil.copytree(sweep, target)
    return target


def _edit_results(run_dir: Path, **changes) -> None:
    data = json.loads((run_dir / "results.json").read_text())
    data.update(changes)
    (run_dir / "results.json").write_text(json.dumps(data))


def test_a_method_name_from_a_file_never_becomes_a_path_outside_the_report(tiny_sweep, tmp_path):
    sweep = _copy(tiny_sweep, tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    _edit_results(sweep / "qlfis", method=f"x/../../../../../../../../{elsewhere}/PWNED")
    out = tmp_path / "report"
    write_report(sweep, out)
    assert list(elsewhere.iterdir()) == []
    written = [p for p in tmp_path.rglob("*.png") if out not in p.parents]
    assert written == []
    assert sorted(p.parent for p in out.rglob("*")) == [out] * len(list(out.rglob("*")))  # no sub-directories


def test_a_planted_link_in_the_report_folder_is_never_written_through(tiny_sweep, tmp_path, capsys):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious data")
    out = tmp_path / "report"
    out.mkdir()
    (out / "report.md").symlink_to(victim)
    assert main([str(tiny_sweep), "--out", str(out)]) == 2
    assert victim.read_text() == "precious data"
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "symbolic link" in err[0] and "report.md" in err[0]


def test_an_out_that_is_a_file_is_one_line(tiny_sweep, tmp_path, capsys):
    out = tmp_path / "a_file"
    out.write_text("x")
    assert main([str(tiny_sweep), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a_file" in err[0] and "not a directory" in err[0]


def test_every_unreadable_checkpoint_is_named(tiny_sweep, tmp_path):
    sweep = _copy(tiny_sweep, tmp_path)
    for k in range(10):
        shutil.copytree(sweep / "qlfis", sweep / f"broken{k}")
        for name in ("last.pt", "best.pt"):
            (sweep / f"broken{k}" / name).write_bytes(b"not a checkpoint")
    text = write_report(sweep, tmp_path / "report").read_text()
    problems = text.split("## What could not be read")[1].split("\n## ")[0]
    for k in range(10):
        assert f"broken{k}/last.pt" in problems, k
        assert f"broken{k}/best.pt" in problems, k


BAD = [{"learners": 1e30}, {"learners": "two"}, {"seed": -1}, {"steps": float("nan")}, {"learning_time_s": "fast"},
       {"status": "done"}, {"evaluation": "none"}, "capture_time_s"]


def test_a_bad_results_file_is_listed_and_skipped_and_the_rest_is_reported(tiny_sweep, tmp_path):
    sweep = _copy(tiny_sweep, tmp_path)
    for k, change in enumerate(BAD):
        shutil.copytree(sweep / "qlfis", sweep / f"bad{k}")
        if change == "capture_time_s":
            data = json.loads((sweep / f"bad{k}" / "results.json").read_text())
            data["evaluation"][0]["capture_time_s"] = ["10.0", None]
            (sweep / f"bad{k}" / "results.json").write_text(json.dumps(data))
        else:
            _edit_results(sweep / f"bad{k}", **change)
    text = write_report(sweep, tmp_path / "report").read_text()
    problems = text.split("## What could not be read")[1].split("\n## ")[0]
    for k in range(len(BAD)):
        assert f"bad{k}/results.json" in problems, BAD[k]
    assert "2 finished run(s)" in text  # classical and qlfis, without the bad ones
    assert "## Capture times (Tables II and IV)" in text
