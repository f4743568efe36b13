"""A run says what it did: status and episodes in results.json, progress lines without a terminal, the compile
announced and kept out of the learning time, the compile decision by the work, a refusal for too many learners."""

from __future__ import annotations

import importlib
import logging
import re
import time

import numpy as np
import pytest
import torch
from conftest import compose, run_train_py

from fuzzytorch.training import RunRefused, Trainer, compile_cache, run, to_config
from fuzzytorch.training.config import Config, TrainConfig, resume_config
from fuzzytorch.training.memory import estimate_memory

run_module = importlib.import_module("fuzzytorch.training.run")  # the module, not the function of that name

SMALL = ["game.max_steps=150", "train.progress=false", "learners=2"]


def test_without_a_terminal_a_progress_line_every_n_episodes_replaces_the_bar(tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="fuzzytorch")
    run(compose(["train.episodes=6", "learners=2", "game.max_steps=150", "log.progress_every=2"]), tmp_path)
    lines = [r.getMessage() for r in caplog.records if r.getMessage().startswith("episode ")]
    assert [line.split(":")[0] for line in lines] == ["episode 2/6", "episode 4/6", "episode 6/6"]
    records = torch.load(tmp_path / "last.pt", weights_only=True)["trainer"]["records"]["capture_step"].numpy()
    for line, last in zip(lines, (2, 4, 6), strict=True):
        window = records[:, last - 2:last]
        rate = float(re.search(r"capture rate (\d\.\d\d)", line).group(1))
        assert rate == pytest.approx((window >= 0).mean(), abs=0.005)
        times = window[window >= 0] * 0.1
        assert (f"median capture time {np.median(times):.1f} s" if times.size else "median capture time -") in line
        assert re.search(r"; \d+ steps/s; \d+ s left$", line), line


def test_the_compile_is_announced_before_it_starts_and_kept_out_of_the_learning_time(tmp_path, caplog, monkeypatch):
    def slow_compile(function, args, key, options):  # stands in for the compile: 1.5 s, then the chunk eagerly
        time.sleep(1.5)
        return function

    monkeypatch.setattr(compile_cache, "compiled_chunk", slow_compile)
    caplog.set_level(logging.INFO, logger="fuzzytorch")
    start = time.perf_counter()
    results = run(compose(["train.episodes=2", *SMALL, "game.max_steps=50", "train.compile=true"]), tmp_path)
    wall = time.perf_counter() - start
    messages = [r.getMessage() for r in caplog.records]
    announce = next(i for i, m in enumerate(messages) if m.startswith("engine: compiling 64 ticks per call for 2 "
                                                                      "learners (about 10-30 s the first time"))
    done = next(i for i, m in enumerate(messages) if m.startswith("engine: compiled in"))
    assert announce < done
    assert results["compile_time_s"] >= 1.5
    assert results["learning_time_s"] < wall - 1.5  # the compile is not learning time (nor in charts/SPS)


@pytest.mark.parametrize(("learners", "episodes"), [(512, 20), (1, 5), (1, 1000)])
def test_the_engine_is_compiled_by_default_whatever_the_budget(learners, episodes):
    """learners=512 train.episodes=20 once ran eagerly for over 10 minutes, and a short budget's eager first part
    made a paused run differ from the straight one: the default is compiled, for every budget."""
    cfg = Config(learners=learners, train=TrainConfig(episodes=episodes))
    assert (cfg.train.compile, cfg.train.threads) == (True, 1)
    assert Trainer(cfg).engine.compiled  # (building the trainer compiles nothing yet)


@pytest.mark.parametrize("threads", [0, -1, 1025])
def test_a_thread_count_outside_1_to_1024_is_refused_at_composition(threads):
    with pytest.raises(ValueError, match=rf"train.threads must be in \[1, 1024\], got {threads}"):
        to_config(compose([f"train.threads={threads}"]))


def test_a_run_sets_its_threads_records_its_engine_and_warns_when_a_resume_changes_it(tmp_path, caplog):
    threads = torch.get_num_threads()
    try:
        results = run(compose(["train.episodes=2", "train.stop_after=1", *SMALL, "train.threads=2"]), tmp_path / "a")
        assert torch.get_num_threads() == 2 and results["engine"] == "eager"
    finally:
        torch.set_num_threads(threads)
    payload = torch.load(tmp_path / "a" / "last.pt", weights_only=True)
    assert payload["engine"] == "eager"
    payload["engine"] = "compiled"  # as if the first part had run compiled
    torch.save(payload, tmp_path / "a" / "last.pt")
    caplog.set_level(logging.WARNING, logger="fuzzytorch")
    resumed = run(resume_config(tmp_path / "a" / "last.pt", {"train.compile": False}), tmp_path / "a")
    assert resumed["status"] == "finished" and resumed["engine"] == "eager"
    assert f"{tmp_path / 'a' / 'last.pt'} was played by the compiled engine, this part runs eager" in caplog.text


def test_too_many_learners_for_the_memory_are_refused_with_the_estimate(tmp_path, monkeypatch):
    cfg = to_config(compose(["learners=1048576"]))  # within the range of `learners`
    need = estimate_memory(cfg)
    assert need > 32 * 2**30  # measured: ~32 GB before it was killed
    assert need == 1048576 * estimate_memory(to_config(compose(["learners=1"])))
    monkeypatch.setattr(run_module, "available_memory", lambda: 16 * 2**30)
    message = (rf"learners=1048576 with train.episodes=1000 needs about {need / 2**30:.1f} GiB \(\d+ KiB per "
               r"learner\), more than the 16.0 GiB available here")
    with pytest.raises(RunRefused, match=message):
        run(cfg, tmp_path / "out")
    assert not (tmp_path / "out").exists()  # refused before anything was built


def test_train_py_refuses_too_many_learners_in_one_line(tmp_path):
    cfg = to_config(compose(["learners=1048576"]))
    available = run_module.available_memory()
    if available is None or estimate_memory(cfg) <= available:
        pytest.skip("this machine has the memory for a million learners")
    proc = run_train_py(["learners=1048576", f"hydra.run.dir={tmp_path / 'out'}"], cwd=tmp_path, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stdout + proc.stderr
    assert "refused: learners=1048576 with train.episodes=1000 needs about" in proc.stdout + proc.stderr


def test_a_resumed_run_keeps_its_engine_whatever_the_episodes_left():
    """Once the engine was chosen by the episodes left, and a resumed run could switch: no longer."""
    cfg = Config(learners=1, train=TrainConfig(episodes=1000))
    trainer = Trainer(cfg)
    assert trainer.engine.compiled
    state = trainer.state_dict()
    state["counters"]["episode"] = torch.tensor([999])  # 2 episodes left
    resumed = Trainer(cfg)
    resumed.load_state_dict(state)
    assert resumed.engine.compiled
