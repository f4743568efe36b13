"""Checkpoints: nothing in one runs, a bad one is named in one line, writes are atomic, resume loses nothing."""

from __future__ import annotations

import dataclasses
import fcntl
import json
import os
import pickle
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import ROOT, compose, read_results, run_train_py

from fuzzytorch.report import write_report
from fuzzytorch.training import CheckpointError, Config, RunRefused, load_trainer, resume_config, run, to_config
from fuzzytorch.training.checkpoint import FORMAT, VERSION, read_checkpoint, save_checkpoint
from fuzzytorch.training.run import LOCK_FILE

SMALL = ["game.max_steps=150", "train.progress=false", "learners=2", "eval.every=2"]


def _without_times(results: dict) -> dict:
    return {k: v for k, v in results.items() if k not in ("learning_time_s", "compile_time_s")}


@pytest.fixture(scope="module")
def paused(tmp_path_factory) -> Path:
    """A run of 6 episodes paused after 3 (its directory)."""
    out = tmp_path_factory.mktemp("paused") / "run"
    run(compose(["train.episodes=6", "train.stop_after=3", *SMALL]), out)
    return out


# ---------------------------------------------------------------------------------------------- nothing runs
class _Payload:
    """Unpickled, it would create the file ``marker``: a harmless stand-in for arbitrary code."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def _crafted(path: Path, marker: Path) -> Path:
    """A checkpoint that looks like ours, with a payload in its configuration; the payload is proven live by
    unpickling it alone (what any full unpickling of the file would do), never by loading the file unsafely."""
    pickle.loads(pickle.dumps(_Payload(marker)))
    assert marker.exists()
    marker.unlink()
    torch.save({"format": FORMAT, "version": VERSION, "kind": "last", "config": _Payload(marker), "trainer": {}},
               path)
    assert not marker.exists()  # saving runs nothing
    return path


@pytest.mark.parametrize("entry", ["resume_config", "run", "load_trainer", "report"])
def test_a_crafted_checkpoint_is_refused_and_its_payload_never_runs(tmp_path, entry):
    marker = tmp_path / "payload-ran"
    run_dir = tmp_path / "sweep" / "0"
    run_dir.mkdir(parents=True)
    crafted = _crafted(run_dir / "last.pt", marker)
    if entry == "resume_config":
        with pytest.raises(CheckpointError) as info:
            resume_config(crafted)
    elif entry == "run":
        with pytest.raises(CheckpointError) as info:
            run(compose([f"resume={crafted}", *SMALL]), tmp_path / "out")
        assert not (tmp_path / "out").exists()  # refused before anything was built
    elif entry == "load_trainer":
        with pytest.raises(CheckpointError) as info:
            load_trainer(crafted)
    else:  # the report reads every run's checkpoints
        run(compose(["train.episodes=2", *SMALL]), tmp_path / "qlfis")
        shutil.copy(tmp_path / "qlfis" / "results.json", run_dir / "results.json")
        shutil.copy(crafted, run_dir / "best.pt")
        text = write_report(tmp_path / "sweep", tmp_path / "report").read_text()
        assert f"{run_dir / 'best.pt'}: refused" in text
    assert not marker.exists()
    if entry != "report":
        message = str(info.value)
        assert message.startswith(f"{crafted}: refused") and "\n" not in message
        assert "nothing in it was run" in message and "(io.open)" in message


def test_train_py_refuses_a_crafted_checkpoint_in_one_line(tmp_path):
    marker = tmp_path / "payload-ran"
    crafted = _crafted(tmp_path / "last.pt", marker)
    proc = run_train_py([f"resume={crafted}", f"hydra.run.dir={tmp_path / 'out'}"], cwd=tmp_path, timeout=120)
    assert proc.returncode == 2
    assert not marker.exists()
    output = proc.stdout + proc.stderr
    assert "Traceback" not in output
    lines = [line for line in output.splitlines() if str(crafted) in line]
    assert len(lines) == 1 and "cannot resume" in lines[0] and "refused" in lines[0], output


def test_checkpoints_hold_only_tensors_and_plain_values(paused):
    def leaves(value):
        if isinstance(value, dict):
            assert all(isinstance(k, str | int) for k in value)
            for v in value.values():
                yield from leaves(v)
        elif isinstance(value, list | tuple):
            for v in value:
                yield from leaves(v)
        else:
            yield value

    for name in ("last.pt", "best.pt"):
        payload = torch.load(paused / name, weights_only=True)
        assert (payload["format"], payload["version"]) == (FORMAT, VERSION)
        kinds = {type(v) for v in leaves(payload)}
        assert kinds <= {torch.Tensor, str, int, float, bool, type(None)}, kinds


# ---------------------------------------------------------------------------------------------- bad files
def _bad_file(kind: str, tmp_path: Path, good: Path) -> Path:
    path = tmp_path / f"{kind}.pt"
    data = good.read_bytes()
    if kind == "missing":
        return path
    if kind == "directory":
        path.mkdir()
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif kind == "random":
        path.write_bytes(random.Random(0).randbytes(4096))
    elif kind == "json":
        path.write_text(json.dumps({"episodes": 6}))
    elif kind == "foreign":  # a torch file of something else
        torch.save(torch.nn.Linear(2, 1).state_dict(), path)
    elif kind == "older":  # a checkpoint of an older fuzzytorch: no format version
        payload = torch.load(good, weights_only=True)
        del payload["format"], payload["version"]
        torch.save(payload, path)
    elif kind == "future":
        torch.save({**torch.load(good, weights_only=True), "version": VERSION + 1}, path)
    return path


BAD_FILES = [
    ("missing", "no such file"),
    ("directory", "is a directory"),
    ("empty", "is empty (0 bytes)"),
    ("truncated", "is truncated or damaged"),
    ("random", "not a file torch.save wrote"),
    ("json", "not a file torch.save wrote (it starts with b'{"),
    ("foreign", "not a fuzzytorch checkpoint"),
    ("older", "older fuzzytorch (no format version)"),
    ("future", f"format version {VERSION + 1}"),
]


@pytest.mark.parametrize(("kind", "problem"), BAD_FILES)
def test_a_bad_resume_file_is_named_in_one_line_before_anything_is_built(tmp_path, paused, kind, problem):
    path = _bad_file(kind, tmp_path, paused / "last.pt")
    for attempt in (lambda: resume_config(path), lambda: run(compose([f"resume={path}", *SMALL]), tmp_path / "out")):
        with pytest.raises(CheckpointError) as info:
            attempt()
        message = str(info.value)
        assert message.startswith(f"{path}: ") and problem in message and "\n" not in message, message
    assert not (tmp_path / "out").exists()


ANOTHER_RUN = [
    ({"game": "case2"}, "is a checkpoint of game=case1, not game=case2"),
    ({"method": "dai"}, "is a checkpoint of method=qlfis, not method=dai"),
    ({"learners": 3}, "learners=2 there, 3 here"),
    ({"seed": 7}, "seed=0 there, 7 here"),
    ({"dtype": "float32"}, "dtype='float64' there, 'float32' here"),
    ({"method.gamma": 0.9}, "method.gamma=0.95 there, 0.9 here"),
    ({"eval.every": 5}, "eval.every=2 there, 5 here"),
    ({"train.episodes": 4}, "train.episodes=4 is below the checkpoint's 6"),
    ({"train.schedule_episodes": 10}, "train.schedule_episodes: the checkpoint's learning rates"),
    ({"train.stop_after": 2}, "train.stop_after=2, but the checkpoint has played 3 episodes"),
]


@pytest.mark.parametrize(("overrides", "problem"), ANOTHER_RUN)
def test_a_change_that_cannot_resume_is_refused_naming_the_setting(paused, overrides, problem):
    with pytest.raises(CheckpointError) as info:
        resume_config(paused / "last.pt", overrides)
    assert str(info.value).startswith(f"{paused / 'last.pt'}: ") and problem in str(info.value), str(info.value)


def test_resuming_from_best_pt_is_refused(paused):
    with pytest.raises(CheckpointError, match=r"is a best\.pt"):
        resume_config(paused / "best.pt")


def test_a_composed_config_that_would_stretch_the_schedule_is_refused(paused, tmp_path):
    """run() with a full config (not resume_config): a grown budget must keep the checkpoint's schedule length."""
    with pytest.raises(CheckpointError, match=r"pass train.schedule_episodes=6"):
        run(compose(["train.episodes=10", f"resume={paused / 'last.pt'}", *SMALL]), tmp_path / "out")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("kind", "override", "problem"), [  # the others: in-process, above
    ("truncated", None, "is truncated or damaged"),
    (None, "game=case2", "is a checkpoint of game=case1, not game=case2")])
def test_train_py_exits_2_with_one_line_on_a_bad_resume(tmp_path, paused, kind, override, problem):
    path = _bad_file(kind, tmp_path, paused / "last.pt") if kind else paused / "last.pt"
    args = [f"resume={path}", f"hydra.run.dir={tmp_path / 'out'}", *([override] if override else [])]
    proc = run_train_py(args, cwd=tmp_path, timeout=120)
    output = proc.stdout + proc.stderr
    assert proc.returncode == 2 and "Traceback" not in output, output
    lines = [line for line in output.splitlines() if str(path) in line]
    assert len(lines) == 1 and problem in lines[0], output
    assert not (tmp_path / "out" / "tensorboard").exists()


# ---------------------------------------------------------------------------------------------- resume
def test_resume_continues_the_checkpoints_own_configuration(paused):
    cfg = resume_config(paused / "last.pt")
    assert (cfg.train.episodes, cfg.train.stop_after, cfg.train.schedule_episodes) == (6, None, 6)
    assert (cfg.learners, cfg.game.max_steps, cfg.eval.every) == (2, 150, 2)  # not the defaults (1, 600, 25)
    assert cfg.resume == str(paused / "last.pt")
    cfg = resume_config(paused / "last.pt", {"train.stop_after": 5, "eval.positions": [[2, 4]],
                                            "log.per_learner_max": 0})
    assert (cfg.train.stop_after, cfg.eval.positions, cfg.log.per_learner_max) == (5, [[2.0, 4.0]], 0)


@pytest.mark.slow  # (compiled, through the trainer: tests/test_engine.py)
def test_a_grown_budget_is_the_uninterrupted_run_of_the_larger_budget(tmp_path):
    """6 episodes, then resumed to 10: bit for bit the run of 10 episodes whose learning rates decrease over 6."""
    small = ["game.max_steps=150", "train.progress=false", "learners=3", "eval.every=2", "seed=4"]
    first = run(compose(["train.episodes=6", *small]), tmp_path / "grown")
    assert first["status"] == "finished"
    grown = run(resume_config(tmp_path / "grown" / "last.pt", {"train.episodes": 10}), tmp_path / "grown")
    straight = run(compose(["train.episodes=10", "train.schedule_episodes=6", *small]), tmp_path / "straight")
    assert (grown["status"], grown["completed_episodes"], grown["episodes"]) == ("finished", 10, 10)
    assert _without_times(grown) == _without_times(straight)
    a = torch.load(tmp_path / "grown" / "last.pt", weights_only=True)["trainer"]
    b = torch.load(tmp_path / "straight" / "last.pt", weights_only=True)["trainer"]
    assert a["records"]["lengths"].shape == (3, 10)
    for part in ("records", "counters"):
        for name, value in a[part].items():
            torch.testing.assert_close(value, b[part][name], rtol=0, atol=0, equal_nan=True, msg=name)
    for name, value in a["agents"]["pursuer"].items():
        torch.testing.assert_close(value, b["agents"]["pursuer"][name], rtol=0, atol=0, msg=name)
    assert len(a["eval_history"]) == len(b["eval_history"]) > 0
    for ra, rb in zip(a["eval_history"], b["eval_history"], strict=True):
        assert set(ra) == set(rb)
        for key in set(ra) - {"learning_time_s"}:  # a wall time: the rest is the same, bit for bit
            np.testing.assert_array_equal(np.asarray(ra[key], dtype=float), np.asarray(rb[key], dtype=float))


def test_learning_rates_keep_their_end_values_after_the_schedule():
    trainer_cfg = to_config(compose(["train.episodes=10", "train.schedule_episodes=4", "learners=2"]))
    from fuzzytorch.training import Trainer

    agent = Trainer(trainer_cfg).agents["pursuer"]
    state = agent.begin_episode(agent.state(), torch.ones(2, dtype=torch.bool), torch.tensor([4, 9]))
    torch.testing.assert_close(state["critic_lr"], torch.tensor([0.01, 0.01], dtype=torch.float64))
    torch.testing.assert_close(state["actor_lr"], torch.tensor([0.001, 0.001], dtype=torch.float64))


def test_a_paused_run_says_so_and_train_py_continues_it_in_its_directory(tmp_path):
    """The reported case: train.episodes=200 train.stop_after=100, then a bare resume= (here 6 and 3)."""
    out = tmp_path / "run"
    args = ["train.episodes=6", "train.stop_after=3", "learners=2", "game.max_steps=150", f"hydra.run.dir={out}"]
    proc = run_train_py(args, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    paused = read_results(out)
    assert (paused["status"], paused["completed_episodes"], paused["episodes"]) == ("paused", 3, 6)
    assert "PAUSED after 3 of 6 episodes" in proc.stdout
    command = proc.stdout.split("continue this run in its directory with:\n")[1].splitlines()[0].strip()
    assert command == f"python train.py resume={out.resolve() / 'last.pt'} hydra.run.dir={out.resolve()}"

    proc = run_train_py(command.split()[2:], cwd=tmp_path)  # exactly the command it printed
    assert proc.returncode == 0, proc.stderr[-3000:]
    finished = read_results(out)
    assert (finished["status"], finished["completed_episodes"], finished["episodes"]) == ("finished", 6, 6)
    assert "PAUSED" not in proc.stdout

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(out / "tensorboard"))
    events.Reload()
    assert [e.step for e in events.Scalars("charts/capture_rate")] == [1, 2, 3, 4, 5, 6]  # one curve


def test_an_interrupted_run_resumes_exactly(tmp_path):
    """A second Ctrl-C stops mid-episode, after the current ticks: status "interrupted", and a checkpoint that
    continues to the uninterrupted result."""
    cfg = compose(["train.episodes=6", *SMALL, "train.chunk=16"])
    straight = run(cfg, tmp_path / "straight")

    from fuzzytorch.training import Trainer
    from fuzzytorch.training.loop import TrainingInterrupted

    original, calls = Trainer.step, []

    def abort_in_episode_3(self, *args, **kwargs):  # a second Ctrl-C, between two chunks of 16 ticks
        out = original(self, *args, **kwargs)
        calls.append(1)
        self.abort_requested = len(calls) == 25  # 10 chunks a game: in the middle of episode 3
        return out

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Trainer, "step", abort_in_episode_3)
        with pytest.raises(TrainingInterrupted):
            run(cfg, tmp_path / "cut")
    cut = read_results(tmp_path / "cut")
    assert (cut["status"], cut["completed_episodes"], cut["evaluation"]) == ("interrupted", 2, [])
    state = torch.load(tmp_path / "cut" / "last.pt", weights_only=True)["trainer"]
    assert (state["game_state"]["steps"] > 0).any()  # saved in the middle of an episode
    resumed = run(resume_config(tmp_path / "cut" / "last.pt"), tmp_path / "cut")
    assert _without_times(resumed) == _without_times(straight)


# ---------------------------------------------------------------------------------------------- writes
def _payload(size: int, value: float) -> dict:
    return {"format": FORMAT, "version": VERSION, "kind": "last", "config": dataclasses.asdict(Config()),
            "trainer": {"x": torch.full((size,), value)}}


def test_two_writers_never_break_each_others_save(tmp_path):
    path = tmp_path / "last.pt"
    save_checkpoint(path, _payload(1, 0.0))
    errors: list[str] = []
    stop = threading.Event()

    def write(value: float) -> None:
        for _ in range(60):
            try:
                save_checkpoint(path, _payload(200_000, value))
            except Exception as error:  # counted, then asserted to be none
                errors.append(f"save: {error!r}")

    def read() -> None:
        reads = 0
        while not stop.is_set() or reads < 50:
            try:
                x = read_checkpoint(path)["trainer"]["x"]
                assert bool((x == x[0]).all())  # one writer's whole payload, never a mix
            except Exception as error:
                errors.append(f"load: {error!r}")
            reads += 1

    writers = [threading.Thread(target=write, args=(v,)) for v in (1.0, 2.0)]
    reader = threading.Thread(target=read)
    reader.start()
    for t in writers:
        t.start()
    for t in writers:
        t.join()
    stop.set()
    reader.join()
    assert errors == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["last.pt"]  # no temporary left behind


KILLED_WRITER = """
import dataclasses, sys, torch
from fuzzytorch.training.checkpoint import FORMAT, VERSION, save_checkpoint
from fuzzytorch.training.config import Config
config = dataclasses.asdict(Config())
i = 0
while True:
    i += 1
    save_checkpoint(sys.argv[1], {"format": FORMAT, "version": VERSION, "kind": "last", "config": config,
                                  "trainer": {"i": i, "x": torch.full((100_000 + i,), float(i))}})
"""


def test_kill_9_at_any_moment_leaves_a_checkpoint_that_loads(tmp_path):
    path = tmp_path / "last.pt"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    rng = random.Random(0)
    for _ in range(6):
        proc = subprocess.Popen([sys.executable, "-c", KILLED_WRITER, str(path)], env=env)
        deadline = time.monotonic() + 60
        while not path.exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(rng.uniform(0.0, 0.5))  # somewhere inside a write, or between two
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        trainer = read_checkpoint(path)["trainer"]
        assert trainer["x"].shape == (100_000 + trainer["i"],) and bool((trainer["x"] == trainer["i"]).all())


# ---------------------------------------------------------------------------------------------- run directories
def test_a_run_directory_holds_one_run(tmp_path):
    out = tmp_path / "run"
    first = run(compose(["method=classical"]), out)
    before = (out / "results.json").read_text()
    with pytest.raises(RunRefused, match=r"already holds another run \(results.json, last.pt, tensorboard\)"):
        run(compose(["method=classical", "seed=1"]), out)
    assert (out / "results.json").read_text() == before and first["seed"] == 0


def test_a_run_directory_in_use_is_refused(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    with (out / LOCK_FILE).open("a+") as held:  # another run holds the directory
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        held.write("pid 12345 since now")
        held.flush()
        with pytest.raises(RunRefused, match=r"is in use by another run \(pid 12345 since now\)"):
            run(compose(["method=classical"]), out)
    assert not (out / "results.json").exists()
    run(compose(["method=classical"]), out)  # released: the directory is free again
    assert json.loads((out / "results.json").read_text())["status"] == "finished"


def test_train_py_refuses_a_second_run_in_a_run_directory(tmp_path):
    out = tmp_path / "run"
    run(compose(["method=classical"]), out)
    proc = run_train_py(["method=classical", "seed=3", f"hydra.run.dir={out}"], cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stdout + proc.stderr
    assert f"refused: {out} already holds another run" in proc.stdout + proc.stderr
    assert read_results(out)["seed"] == 0


def test_results_arrays_are_exact_copies_after_resume(paused, tmp_path):
    """The records of the episodes played before the pause come back unchanged."""
    before = torch.load(paused / "last.pt", weights_only=True)["trainer"]["records"]
    shutil.copytree(paused, tmp_path / "run")
    run(resume_config(tmp_path / "run" / "last.pt"), tmp_path / "run")
    after = torch.load(tmp_path / "run" / "last.pt", weights_only=True)["trainer"]["records"]
    played = (before["lengths"] > 0).numpy()
    for name in ("capture_step", "returns", "td_abs", "lengths"):
        np.testing.assert_array_equal(after[name].numpy()[played], before[name].numpy()[played])
    stats = before["agent_stats"]["pursuer"]  # the agent's per-episode statistics (QLFIS: share of clipped ticks)
    assert set(stats) == {"clipped"}
    for name, table in stats.items():
        np.testing.assert_array_equal(after["agent_stats"]["pursuer"][name].numpy()[played], table.numpy()[played])


@pytest.mark.slow
def test_a_training_killed_at_any_moment_resumes_to_the_uninterrupted_result(tmp_path):
    """kill -9 of train.py while it checkpoints every episode, then the printed resume command: no work is lost
    beyond the last checkpoint, and the result is the uninterrupted run's, in the default (compiled) engine."""
    args = ["train.episodes=12", "learners=2", "game.max_steps=100", "train.checkpoint_every=1", "eval.every=3",
            "train.progress=false", "train.compile=true"]
    straight = run(compose(args), tmp_path / "straight")
    out = tmp_path / "killed"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, str(ROOT / "train.py"), *args, f"hydra.run.dir={out}"], cwd=tmp_path,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not (out / "last.pt").exists() and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(random.Random(1).uniform(0.2, 1.0))
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = read_checkpoint(out / "last.pt")["trainer"]["logged_upto"]
    assert 1 <= done < 12 and not (out / "results.json").exists()  # killed in the middle
    proc = run_train_py([f"resume={out / 'last.pt'}", f"hydra.run.dir={out}"], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert _without_times(read_results(out)) == _without_times(straight)
