"""A run's directory, its checkpoints and its settings, tried as an attacker and as a careless user would: every bad
input is refused in one line before anything runs, nothing is written through a planted link, no stop is a dead
end."""

from __future__ import annotations

import errno
import importlib
import json
import logging
import os
import shlex
from pathlib import Path

import pytest
import torch
from conftest import compose

from fuzzytorch.training import CheckpointError, RunRefused, resume_config, run, run_command, to_config
from fuzzytorch.training.checkpoint import save_checkpoint
from fuzzytorch.training.progress import ProgressBar, ProgressLog
from fuzzytorch.training.run import LOCK_FILE, hydra_value, resume_command
from fuzzytorch.training.rundir import check_run_directory

run_module = importlib.import_module("fuzzytorch.training.run")
TINY = ["learners=2", "game.max_steps=60", "train.progress=false", "eval.every=1"]


@pytest.fixture(scope="module")
def paused(tmp_path_factory) -> Path:
    """A two-learner run of 4 episodes paused after 2: its last.pt."""
    out = tmp_path_factory.mktemp("paused") / "run"
    run(compose([*TINY, "train.episodes=4", "train.stop_after=2"]), out)
    return out / "last.pt"


# ---------------------------------------------------------------------------------------------- settings
@pytest.mark.parametrize(("override", "message"), [
    ("+train.epsiodes=5", "train.epsiodes is not a setting; did you mean train.episodes?"),
    ("+foo=1", "foo is not a setting"),
    ("+method.gama=0.5", "did you mean method.gamma?"),
    ("game.time_step=1e308", r"game.time_step must be in \(0, 1\] \(seconds per step"),
    ("game.pursuer_speed=1e308", r"game.pursuer_speed must be in \(0, 1000\]"),
    ("train.start_extent=1e308", r"train.start_extent must be in \(0, 10000\] \(metres"),
    ("method.exploration_std=1e308", r"method.exploration_std must be in \(0, 3.14159\] \(radians"),
    ("method.critic_lr_start=1e308", r"method.critic_lr_start must be in \[0, 1e\+06\] \(beyond, a TD step"),
    ("method.actor_lr_end=1e7", r"method.actor_lr_end must be in \[0, 1e\+06\]"),
    ("eval.positions=[[1e300,0]]", r"eval.positions must lie within ±10000 m"),
])
def test_unknown_keys_and_values_past_their_bounds_are_refused_at_composition(override, message):
    with pytest.raises(ValueError, match=message):
        to_config(compose([override]))


def test_the_checkpoint_is_read_once_on_resume(paused, monkeypatch, tmp_path):
    import fuzzytorch.training.checkpoint as checkpoint

    loads = []
    real = torch.load
    monkeypatch.setattr(checkpoint.torch, "load", lambda *a, **k: loads.append(a) or real(*a, **k))
    monkeypatch.setattr(run_module, "command_line_overrides", lambda cfg: {})
    out = tmp_path / "resumed"
    assert run_command(compose([f"resume={paused}"]), out) == 0
    assert len(loads) == 1


# ---------------------------------------------------------------------------------------------- checkpoints
def _damaged(paused: Path, tmp_path: Path, change) -> Path:
    payload = torch.load(paused, weights_only=True)
    change(payload["trainer"])
    path = tmp_path / "damaged" / "last.pt"
    path.parent.mkdir()
    save_checkpoint(path, payload)
    return path


def _set(path: str, value):
    def change(state):  # an agent's state has dotted keys of its own: "agents.pursuer.<its key>"
        parts = path.split(".")
        *parents, leaf = [*parts[:2], ".".join(parts[2:])] if parts[0] == "agents" else parts
        for p in parents:
            state = state[p]
        state[leaf] = value(state[leaf]) if callable(value) else value
    return change


DAMAGES = {
    "counters of the wrong shape": (_set("counters.episode", lambda t: torch.ones(5, dtype=torch.int64)),
                                    "counters.episode is torch.int64 of shape [5], this run's is torch.int64 of "
                                    "shape [2]"),  # (or: its counters do not fit together)
    "a negative episode counter": (_set("counters.episode", lambda t: -t), "counters.episode must lie in [1, 5]"),
    "a float episode counter": (_set("counters.episode", lambda t: t.double()), "counters.episode is torch.float64"),
    "a game state of the wrong shape": (_set("game_state.x_p", lambda t: t[:1]), "game_state.x_p is"),
    "NaN actor parameters": (_set("agents.pursuer.actor.consequents", lambda t: t * float("nan")),
                             "agents.pursuer.actor.consequents holds NaN or infinite values"),
    "zero widths": (_set("agents.pursuer.actor.antecedent.sigmas", lambda t: t * 0),
                    "agents.pursuer.actor.antecedent.sigmas (Gaussian widths) must be nonzero"),
    "a rule table of another run": (_set("agents.pursuer.actor.rules.rule_index", lambda t: t.flip(0)),
                                    "rule_index differs from what this run's configuration builds"),
    "a missing tensor": (lambda state: state["agents"]["pursuer"].pop("critic_lr"), "lacks the tensor"),
}


@pytest.mark.parametrize("damage", list(DAMAGES))
def test_a_damaged_checkpoint_is_refused_in_one_line_before_anything_runs(paused, tmp_path, damage):
    change, message = DAMAGES[damage]
    path = _damaged(paused, tmp_path, change)
    with pytest.raises(CheckpointError) as info:
        run(resume_config(path), path.parent)
    text = str(info.value)
    assert message in text or "its counters do not fit together" in text
    assert str(path) in text and "\n" not in text
    assert sorted(p.name for p in path.parent.iterdir()) == ["last.pt"]  # nothing ran, nothing was written


# ---------------------------------------------------------------------------------------------- the directory
def test_a_planted_lock_link_is_never_written_through(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious data")
    out = tmp_path / "run"
    out.mkdir()
    (out / LOCK_FILE).symlink_to(victim)
    with pytest.raises(RunRefused, match="symbolic link"):
        run(compose(["method=classical"]), out)
    assert victim.read_text() == "precious data"


def test_a_planted_results_link_is_a_run_that_is_refused(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious data")
    out = tmp_path / "run"
    out.mkdir()
    (out / "results.json").symlink_to(victim)
    with pytest.raises(RunRefused, match="already holds another run"):
        run(compose(["method=classical"]), out)
    assert victim.read_text() == "precious data"


def test_a_finished_run_removes_its_lock_and_says_where_its_files_are(tmp_path, capsys):
    out = tmp_path / "run"
    run(compose(["method=classical"]), out)
    assert not (out / LOCK_FILE).exists()
    assert f"files (results.json, last.pt, tensorboard) in {out.resolve()}" in capsys.readouterr().out


@pytest.mark.parametrize("case", ["a file", "under a file", "a long name"])
def test_a_run_directory_that_cannot_be_one_is_refused_in_one_line(tmp_path, case):
    if case == "a file":
        out = tmp_path / "run"
        out.write_text("x")
        message = "is a file, not a directory"
    elif case == "under a file":
        (tmp_path / "parent").write_text("x")
        out = tmp_path / "parent" / "run"
        message = "(a parent of the run directory"
    else:
        out = tmp_path / ("r" * 300)
        message = "300 bytes long, more than the 255"
    for refuse in (lambda: check_run_directory(out), lambda: run(compose(["method=classical"]), out)):
        with pytest.raises(RunRefused) as info:
            refuse()
        assert message in str(info.value) and "\n" not in str(info.value)


def test_a_run_killed_before_its_first_checkpoint_is_no_dead_end(tmp_path, caplog):
    out = tmp_path / "run"
    (out / "tensorboard").mkdir(parents=True)
    (out / "tensorboard" / "events.out.tfevents.1").write_bytes(b"old curves")
    (out / LOCK_FILE).write_text("pid 1 since long ago")  # its process is dead: the lock is not held
    (out / ".last.pt.k1ll3d.tmp").write_bytes(b"half a checkpoint")
    caplog.set_level(logging.INFO, logger="fuzzytorch")
    # resuming it says what to do
    code = run_command(compose([f"resume={out / 'last.pt'}"]), out)
    assert code == 2
    assert "stopped before its first checkpoint: there is nothing to resume; start it again there" in caplog.text
    # a fresh run into it proceeds, and clears what the killed one left
    run(compose([*TINY, "train.episodes=1"]), out)
    assert not (out / ".last.pt.k1ll3d.tmp").exists()
    assert not (out / "tensorboard" / "events.out.tfevents.1").exists()
    assert json.loads((out / "results.json").read_text())["status"] == "finished"


def test_stopped_at_once_before_the_first_checkpoint_says_so(tmp_path, monkeypatch, caplog):
    from fuzzytorch.training.loop import Trainer

    def stop(self):
        raise KeyboardInterrupt

    monkeypatch.setattr(Trainer, "train", stop)
    out = tmp_path / "run"
    assert run_command(compose([*TINY, "train.episodes=2"]), out) == 130
    assert "before the first checkpoint: nothing to resume" in caplog.text
    assert "is whole" not in caplog.text
    assert not (out / LOCK_FILE).exists()


def test_a_full_disk_is_one_line_and_the_last_checkpoint_stays(paused, tmp_path, monkeypatch, caplog):
    def full(path, text):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(run_module, "write_text", full)
    monkeypatch.setattr(run_module, "command_line_overrides", lambda cfg: {})
    out = tmp_path / "run"
    out.mkdir()
    (out / "last.pt").write_bytes(paused.read_bytes())
    assert run_command(compose([f"resume={out / 'last.pt'}"]), out) == 2
    lines = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(lines) == 1 and "No space left on device" in lines[0] and "last.pt is whole" in lines[0]
    assert resume_config(out / "last.pt").train.episodes == 4  # still a whole checkpoint


def test_resume_from_a_fifo_is_refused_at_once(tmp_path):
    fifo = tmp_path / "last.pt"
    os.mkfifo(fifo)
    with pytest.raises(CheckpointError, match="not a regular file"):
        resume_config(fifo)


@pytest.mark.parametrize("name", ["plain", "with space", "a(b)", "x;y", "it's", "back\\slash'"])
def test_the_printed_resume_command_reads_back_through_the_shell_and_hydra(tmp_path, name):
    from hydra.core.override_parser.overrides_parser import OverridesParser

    out = tmp_path / name
    words = shlex.split(resume_command(out))[2:]
    parsed = OverridesParser.create().parse_overrides(words)
    assert [(o.key_or_group, o.value()) for o in parsed] == [
        ("resume", str(out.resolve() / "last.pt")), ("hydra.run.dir", str(out.resolve()))]
    assert hydra_value("outputs/2026-01-01/12-00-00") == "outputs/2026-01-01/12-00-00"  # plain stays plain


# ---------------------------------------------------------------------------------------------- progress
def test_the_time_left_leaves_the_compile_out(monkeypatch, caplog):
    from fuzzytorch.training import Trainer

    trainer = Trainer(to_config(compose([*TINY, "train.episodes=10", "train.compile=false"])))
    now = [100.0]
    monkeypatch.setattr("fuzzytorch.training.progress.time.perf_counter", lambda: now[0])
    progress = ProgressLog(trainer, every=1)
    trainer.episode.fill_(3)  # two episodes played...
    now[0] += 62.0  # ...in 62 s, 60 of them compiling
    trainer.compile_time += 60.0
    caplog.set_level(logging.INFO, logger="fuzzytorch")
    progress(trainer, 2)
    assert "8 s left" in caplog.text  # 1 s an episode, 8 to go: not 4 min


def test_the_bar_appears_after_the_compile(capsys):
    from fuzzytorch.training import Trainer

    cfg = to_config(compose([*TINY, "train.episodes=3", "train.compile=false"]))
    bar = ProgressBar(cfg, Trainer(cfg))
    assert bar.bar is None  # nothing drawn yet: the compile's log line stands on its own line
    bar.close()


def test_classical_decides_nothing_about_compiling(tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="fuzzytorch")
    run(compose(["method=classical"]), tmp_path / "run")
    assert "compil" not in caplog.text


def test_the_robust_preset_says_at_composition_which_budget_it_was_validated_for(caplog):
    caplog.set_level(logging.WARNING, logger="fuzzytorch")
    to_config(compose(["method=qlfis_robust"]))
    assert not caplog.records
    to_config(compose(["method=qlfis_robust", "train.episodes=200"]))
    assert "method=qlfis_robust was validated at train.episodes=1000" in caplog.text
    assert "at 200 episodes 16 of 32 learners of case 1 were within 5 %" in caplog.text
