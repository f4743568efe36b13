"""scripts/comparison.sh: every run of the comparison, two at a time, one thread each; a failed run stops nothing and
is named.  ``python`` is replaced by a stand-in on PATH that records its command line, so no training runs here."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest
from conftest import ROOT

FAKE_PYTHON = """#!/usr/bin/env bash
# train.py: write results.json into hydra.run.dir (dai_case2 fails); -m fuzzytorch.report: write OUT/report
if [ "$1" = "-m" ]; then mkdir -p "$3/report" && echo report > "$3/report/report.md"; exit 0; fi
for a in "$@"; do case $a in hydra.run.dir=*) dir=${a#hydra.run.dir=};; esac; done
name=$(basename "$dir")
echo "$name $OMP_NUM_THREADS $*" >> "$CALLS"
touch "$RUNNING/$name"; ls "$RUNNING" | wc -l >> "$CONCURRENT"; sleep 0.02; rm "$RUNNING/$name"
[ "$name" = dai_case2 ] && { echo "diverged" >&2; exit 3; }
mkdir -p "$dir" && echo '{"status": "finished"}' > "$dir/results.json"
"""
LEARNING = ("qlfis", "qlfis_robust", "dai", "qlearning", "facl", "rgfacl")
RUNS = {f"{m}_case{c}" for m in LEARNING for c in (1, 2, 3)} | {"classical_case1", "classical_case2"}


@pytest.mark.skipif(shutil.which("bash") is None or sys.platform == "win32", reason="needs bash")
def test_comparison_runs_every_configuration_and_names_the_failure(tmp_path):
    bin_dir, running = tmp_path / "bin", tmp_path / "running"
    bin_dir.mkdir()
    running.mkdir()
    (bin_dir / "python").write_text(FAKE_PYTHON)
    (bin_dir / "python").chmod(0o755)
    calls, concurrent = tmp_path / "calls.txt", tmp_path / "concurrent.txt"
    env = dict(os.environ, PATH=f"{bin_dir}{os.pathsep}{os.environ['PATH']}", CALLS=str(calls),
               RUNNING=str(running), CONCURRENT=str(concurrent), OMP_NUM_THREADS="4")
    out = tmp_path / "out"

    def comparison() -> subprocess.CompletedProcess:
        return subprocess.run(["bash", str(ROOT / "scripts" / "comparison.sh"), str(out), "train.episodes=5"],
                              env=env, capture_output=True, text=True, timeout=60)

    proc = comparison()
    assert proc.returncode == 1
    assert proc.stderr.splitlines()[-1].startswith(f"dai_case2 (exit 3, see {out}/dai_case2.log)")
    lines = [line.split() for line in calls.read_text().splitlines()]
    assert {line[0] for line in lines} == RUNS and len(lines) == len(RUNS)  # the failure stopped nothing
    for name, threads, *argv in lines:
        method, case = name.rsplit("_", 1)
        assert threads == "1"  # one thread per process
        assert argv[0] == "train.py"
        assert {f"method={method}", f"game={case}", "learners=32", "train.episodes=5"} <= set(argv)
    assert {int(n) for n in concurrent.read_text().split()} <= {1, 2} and "2" in concurrent.read_text().split()
    assert (out / "report" / "report.md").exists()
    assert sorted(p.parent.name for p in out.glob("*/results.json")) == sorted(RUNS - {"dai_case2"})
    assert json.loads((out / "qlfis_case1" / "results.json").read_text())["status"] == "finished"

    calls.unlink()
    assert comparison().returncode == 1  # a second call runs only what has no results
    assert [line.split()[0] for line in calls.read_text().splitlines()] == ["dai_case2"]

    calls.unlink()
    part = subprocess.run(["bash", str(ROOT / "scripts" / "comparison.sh"), str(tmp_path / "part")],
                          env={**env, "CASES": "case1", "METHODS": "qlfis dai"}, capture_output=True, text=True,
                          timeout=60)
    assert part.returncode == 0, part.stderr
    assert sorted(line.split()[0] for line in calls.read_text().splitlines()) == [
        "classical_case1", "dai_case1", "qlfis_case1"]
