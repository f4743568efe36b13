"""``python train.py``'s answer to a bad command line is one line on stderr, naming the parameter and the nearest
known names, exit code 2, and nothing written; the run directory says what ran."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import yaml
from conftest import ROOT, read_results, run_train_py

from fuzzytorch.training.command import check_command_line, hydra_flags, main

CONF = ROOT / "conf"


@pytest.mark.parametrize(("argv", "message"), [
    (["game=case9"], "game=case9: no such game; did you mean game=case3? (one of cartpole, case1, case2, "
                     "case3, case3_distance, gymnasium, mountain_car_continuous, multi_pursuer, pendulum)"),
    (["method=qlfsi"], "method=qlfsi: no such method; did you mean method=qlfis?"),
    (["train.epsiodes=5"], "train.epsiodes is not a setting; did you mean train.episodes?"),
    (["+train.epsiodes=5"], "train.epsiodes is not a setting; did you mean train.episodes?"),
    (["+foo=1"], "foo is not a setting"),
    (["train.episodes=inf"], "train.episodes must be an integer, got 'inf'"),
    (["learners=two"], "learners must be an integer, got 'two'"),
    (["train.progress=maybe"], "train.progress must be true or false, got 'maybe'"),
    (["method.gamma=2"], "invalid configuration: method.gamma must be in (0, 1], got 2.0"),
    (["eval.positions=[[0,0.05]]"], "eval.positions must be farther than the capture radius"),
    (["x=("], "cannot read the override 'x=('"),
    # the game's yaml tunes the actor-critics' settings: the refusal says why the method cannot play it at all
    (["game=pendulum", "method=fql"], "invalid configuration: method=fql needs a discrete action; game=pendulum has "
                                      "Box(names=('torque',)"),
    (["-m", "seed=0,1", "method=qlfis,qlfsi"], "method=qlfsi: no such method"),  # every job of a sweep
    # a key a config file sets that the method lacks: the key and the file
    (["method=classical", "tuning=pendulum_facl"], "method.exploration_std: Key 'exploration_std' not in "
                                                   "'ClassicalConfig' (set by conf/tuning/pendulum_facl.yaml)"),
])
def test_a_bad_command_line_is_one_line_naming_the_parameter(argv, message, tmp_path):
    error, _ = check_command_line(argv, CONF)
    assert error is not None and message in error and "\n" not in error


def test_a_good_command_line_passes_and_names_its_directory(tmp_path):
    assert check_command_line(["learners=2", f"hydra.run.dir={tmp_path / 'r'}"], CONF) == (None, str(tmp_path / "r"))
    assert check_command_line(["-m", "seed=0,1", "method=qlfis,classical"], CONF) == (None, None)


def test_train_py_answers_in_one_line_and_writes_nothing(tmp_path):
    proc = run_train_py(["+train.epsiodes=5", "train.episodes=2"], cwd=tmp_path, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "train.py: invalid configuration: train.epsiodes is not a setting; did you mean " \
                                  "train.episodes?"
    assert list(tmp_path.iterdir()) == []  # no outputs/<date>/<time>/
    proc = run_train_py([f"resume={tmp_path / 'gone' / 'last.pt'}"], cwd=tmp_path, timeout=120)  # refused in the job
    assert proc.returncode == 2 and "cannot resume" in proc.stdout and "no such file" in proc.stdout
    assert list(tmp_path.iterdir()) == []  # the directory Hydra made for it is gone again
    other = tmp_path / "other"  # another run's directory: a refused run leaves its record alone
    (other / ".hydra").mkdir(parents=True)
    (other / "results.json").write_text("{}")
    (other / ".hydra" / "config.yaml").write_text("learners: 2\n")
    proc = run_train_py(["method=classical", f"hydra.run.dir={other}"], cwd=tmp_path, timeout=120)
    assert proc.returncode == 2 and proc.stderr.strip().startswith(f"train.py: refused: {other} already holds")
    assert (other / ".hydra" / "config.yaml").read_text() == "learners: 2\n"
    assert sorted(p.name for p in other.iterdir()) == [".hydra", "results.json"]


@pytest.mark.slow
def test_the_run_directory_says_what_ran_and_a_refused_run_leaves_it_alone(tmp_path):
    """A paused run in a directory whose name Hydra's lexer needs quoted; its printed resume command, run by the
    shell, continues it and the record says what ran; a second run there is refused and changes nothing."""
    out = tmp_path / "it's (a;run)"
    proc = run_train_py(["train.episodes=2", "train.stop_after=1", "learners=2", "game.max_steps=60",
                         "train.progress=false", f"hydra.run.dir='{out}'".replace("'s", "\\'s")], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    command = proc.stdout.split("continue this run in its directory with:\n")[1].splitlines()[0].strip()
    assert f"files (results.json, last.pt, best.pt, tensorboard) in {out.resolve()}" in proc.stdout
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run(["bash", "-c", command.replace("python train.py", f"{sys.executable} {ROOT / 'train.py'}")],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert read_results(out)["status"] == "finished"
    record = yaml.safe_load((out / ".hydra" / "config.yaml").read_text())
    assert (record["learners"], record["train"]["episodes"], record["game"]["max_steps"]) == (2, 2, 60)
    assert record["resume"] == str(out.resolve() / "last.pt")
    assert not (out / ".fuzzytorch.lock").exists() and "resumed from" in (out / "train.log").read_text()
    before = {p.name: p.read_bytes() for p in (out / ".hydra").iterdir()}
    proc = run_train_py(["method=classical", f"hydra.run.dir='{out}'".replace("'s", "\\'s")], cwd=tmp_path,
                        timeout=120)
    assert proc.returncode == 2 and "already holds another run" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert {p.name: p.read_bytes() for p in (out / ".hydra").iterdir()} == before


@pytest.mark.parametrize(("argv", "kind", "overrides"), [
    (["--cfg", "job", "learners=2"], "print", ["learners=2"]),
    (["--info"], "print", []),
    (["--help", "+foo=1"], "print", ["+foo=1"]),
    (["-m", "seed=0,1"], "run", ["-m", "seed=0,1"]),
    (["-m", "--help", "seed=0,1"], "print", ["-m", "seed=0,1"]),
    (["--config-name", "other"], "hydra", []),
])
def test_hydra_flags_are_told_apart_from_overrides(argv, kind, overrides):
    assert hydra_flags(argv) == (kind, overrides)


def test_two_of_hydras_modes_at_once_are_one_line():
    with pytest.raises(ValueError, match=r"only one of .* got --multirun and --cfg"):
        hydra_flags(["-m", "--cfg", "job", "seed=0,1"])


def test_cfg_job_prints_the_configuration_that_would_run(monkeypatch, capsys, tmp_path):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["train.py", "--cfg", "job", "train.episodes=5", "method=facl"])
    main(CONF)
    printed = yaml.safe_load(capsys.readouterr().out)
    assert (printed["train"]["episodes"], printed["method"]["name"]) == (5, "facl")
    assert list(tmp_path.iterdir()) == []  # nothing written, no run directory


@pytest.mark.parametrize("flags", [["--cfg", "job"], ["--info", "config"], ["--help"]])
def test_a_bad_key_beside_hydras_flags_is_one_line(flags, monkeypatch, capsys, tmp_path):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["train.py", *flags, "+train.epsiodes=5"])
    with pytest.raises(SystemExit) as stop:
        main(CONF)
    assert stop.value.code == 2
    assert capsys.readouterr().err == ("train.py: invalid configuration: train.epsiodes is not a setting; did you "
                                       "mean train.episodes?\n")
    assert list(tmp_path.iterdir()) == []
