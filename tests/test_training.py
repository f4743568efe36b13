"""QLFIS end to end: train.py, results.json, TensorBoard, checkpoints, determinism, resume, bad configs."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from conftest import compose, read_results, run_train_py

from fuzzytorch import paper
from fuzzytorch.training import Trainer, run, to_config
from fuzzytorch.training.loop import AllLearnersDiverged, training_starts

TABLE_II = paper.CAPTURE_TIMES[1]["classical"]
RESULT_KEYS = {"game", "method", "seed", "learners", "episodes", "completed_episodes", "status", "learning_time_s",
               "compile_time_s", "engine", "steps", "evaluation", "diverged"}
ROW_KEYS = {"evader_start", "pursuer", "evader", "controller", "capture_time_s"}


def test_train_py_end_to_end(tmp_path):
    out = tmp_path / "run"
    proc = run_train_py(["train.episodes=5", "learners=2", f"hydra.run.dir={out}"], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = read_results(out)
    assert set(results) == RESULT_KEYS
    assert (results["game"], results["method"], results["seed"], results["learners"], results["episodes"]) == (
        "case1", "qlfis", 0, 2, 5)
    assert (results["status"], results["completed_episodes"]) == ("finished", 5)
    assert results["steps"] > 0 and results["learning_time_s"] > 0 and results["diverged"] == []
    rows = results["evaluation"]
    assert all(set(r) == ROW_KEYS for r in rows)
    learned = [r for r in rows if r["pursuer"] == "learned"]
    assert {tuple(r["evader_start"]) for r in learned} == set(TABLE_II)
    assert {r["controller"] for r in learned} == {"final", "best"}
    assert all(len(r["capture_time_s"]) == 2 for r in learned)
    assert all(v is None or (isinstance(v, float) and v > 0) for r in learned for v in r["capture_time_s"])
    classical = {tuple(r["evader_start"]): r["capture_time_s"] for r in rows if r["pursuer"] == "classical"}
    assert classical == {k: [v] for k, v in TABLE_II.items()}
    assert (out / "last.pt").exists() and (out / "best.pt").exists()
    assert "classical" in proc.stdout and "paper qlfis" in proc.stdout  # the summary table
    log_file = (out / "train.log").read_text()
    for text in (proc.stdout, log_file):  # the console and Hydra's log file, without a terminal
        assert "engine: eager (train.compile=false)" in text  # which engine plays the ticks
        assert "episode 5/5: capture rate" in text  # progress lines instead of the bar

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(out / "tensorboard"))
    events.Reload()
    scalars = set(events.Tags()["scalars"])
    for tag in ["charts/capture_rate", "charts/episodic_return", "losses/td_error", "charts/SPS"]:
        assert tag in scalars
    assert [e.step for e in events.Scalars("charts/capture_rate")] == [1, 2, 3, 4, 5]
    assert "per_learner/episodic_return/learner_1" in scalars
    assert any(t.startswith("params/pursuer/") for t in events.Tags()["histograms"])
    assert "memberships/pursuer" in events.Tags()["images"]
    assert any("decision_table" in t for t in events.Tags()["tensors"])


def test_classical_reproduces_table_ii_through_results_json(tmp_path):
    results = run(compose(["method=classical", "game=case1"]), tmp_path)
    rows = results["evaluation"]
    assert all(r["pursuer"] == r["evader"] == "classical" for r in rows)
    assert {tuple(r["evader_start"]): r["capture_time_s"] for r in rows} == {k: [v] for k, v in TABLE_II.items()}
    assert results["steps"] == 0


def test_eval_positions_override(tmp_path):
    results = run(compose(["method=classical", "eval.positions=[[-6,7],[2,4]]"]), tmp_path)
    assert [r["evader_start"] for r in results["evaluation"]] == [[-6.0, 7.0], [2.0, 4.0]]
    assert [r["capture_time_s"] for r in results["evaluation"]] == [[TABLE_II[-6.0, 7.0]], [TABLE_II[2.0, 4.0]]]


def test_same_command_twice_gives_identical_results(tmp_path, small_overrides):
    cfg = compose(["train.episodes=6", "learners=3", "eval.every=2", *small_overrides])
    a, b = run(cfg, tmp_path / "a"), run(cfg, tmp_path / "b")
    a.pop("learning_time_s"), b.pop("learning_time_s")
    assert a == b


@pytest.mark.slow  # (compiled, the default engine: tests/test_engine.py; eagerly for FACL: tests/test_facl.py)
def test_learner_k_of_a_batch_is_the_single_run_with_seed_plus_k(small_overrides):
    batch = Trainer(to_config(compose(["train.episodes=4", "learners=3", "seed=5", *small_overrides])))
    batch.train()
    single = Trainer(to_config(compose(["train.episodes=4", "learners=1", "seed=7", *small_overrides])))
    single.train()
    np.testing.assert_array_equal(batch.capture_step[2], single.capture_step[0])
    np.testing.assert_allclose(batch.returns[2], single.returns[0], rtol=1e-12)
    for name, p in batch.agents["pursuer"].actor.named_parameters():
        q = dict(single.agents["pursuer"].actor.named_parameters())[name]
        torch.testing.assert_close(p[2], q[0], rtol=1e-10, atol=1e-12)


@pytest.mark.slow  # 30 s; the default run resumes exactly in test_checkpoints and test_facl
def test_resume_equals_the_uninterrupted_run(tmp_path, small_overrides):
    base = ["train.episodes=20", "learners=2", "eval.every=5", *small_overrides]
    straight = run(compose(base), tmp_path / "straight")
    first = run(compose([*base, "train.stop_after=10"]), tmp_path / "first")
    assert first["steps"] < straight["steps"]
    resumed = run(compose([*base, f"resume={tmp_path / 'first' / 'last.pt'}"]), tmp_path / "second")
    for r in (straight, resumed):
        r.pop("learning_time_s")
    assert resumed == straight
    a = torch.load(tmp_path / "straight" / "last.pt", weights_only=True)["trainer"]["agents"]["pursuer"]
    b = torch.load(tmp_path / "second" / "last.pt", weights_only=True)["trainer"]["agents"]["pursuer"]
    assert {"actor.consequents", "critic.antecedent.centers", "critic_trace.consequents", "critic_lr"} <= set(a)
    assert set(a) == set(b)
    for name, value in a.items():  # parameters, eligibility traces, learning rates, σ_n, keys
        torch.testing.assert_close(value, b[name], rtol=0, atol=0, msg=name)


def test_resume_refuses_a_different_run(tmp_path, small_overrides):
    run(compose(["train.episodes=2", "learners=2", *small_overrides]), tmp_path / "a")
    with pytest.raises(ValueError, match="learners"):
        run(compose(["train.episodes=2", "learners=3", f"resume={tmp_path / 'a' / 'last.pt'}", *small_overrides]),
            tmp_path / "b")


BAD_OVERRIDES = [
    ("method.gamma=2", "method.gamma"),
    ("method.lam=-0.5", "method.lam"),
    ("method.critic_lr_start=-1", "method.critic_lr_start"),
    ("method.exploration_std=0", "method.exploration_std"),
    ("method.critic_inputs=foo", "method.critic_inputs"),
    ("learners=0", "learners"),
    ("seed=-3", "seed"),
    ("game.capture_radius=-1", "game.capture_radius"),
    ("game.pursuer_speed=0", "game.pursuer_speed"),
    ("game.pursuer_max_steer=2", "game.pursuer_max_steer"),
    ("game.time_step=0", "game.time_step"),
    ("game.case=4", "game.case"),
    ("train.episodes=0", "train.episodes"),
    ("train.stop_after=5000", "train.stop_after"),
    ("eval.every=-1", "eval.every"),
    ("eval.positions=[[1,2,3]]", "eval.positions"),
    ("dtype=float16", "dtype"),
    ("device=tpu", "device"),
]


@pytest.mark.parametrize(("override", "key"), BAD_OVERRIDES)
def test_bad_values_fail_at_composition_naming_the_key(override, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        to_config(compose([override]))


@pytest.mark.parametrize("override", ["method.gamm=0.9", "trian.episodes=3", "learners=abc", "game=case9"])
def test_typos_and_wrong_types_fail_at_composition(override):
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    with pytest.raises((HydraException, OmegaConfBaseException)) as info:
        compose([override])
    assert override.split("=")[0].split(".")[-1] in str(info.value) or "case9" in str(info.value)


def test_train_py_reports_a_bad_value_and_exits_nonzero(tmp_path):
    proc = run_train_py(["method.gamma=2", f"hydra.run.dir={tmp_path}"], cwd=tmp_path, timeout=120)
    assert proc.returncode != 0
    assert "method.gamma must be in (0, 1], got 2" in proc.stderr + proc.stdout


def test_a_diverging_learner_is_frozen_reported_and_the_others_go_on(tmp_path, small_overrides):
    cfg = to_config(compose(["train.episodes=3", "learners=3", *small_overrides]))
    trainer = Trainer(cfg)
    with torch.no_grad():  # poison learner 1's critic: its TD error is non-finite at the first tick
        trainer.agents["pursuer"].critic.consequents[1, 4] = float("inf")
    trainer.train()
    assert trainer.frozen.tolist() == [False, True, False]
    assert [(d.learner, d.episode, d.parameters) for d in trainer.divergences] == [
        (1, 1, ["critic.consequents"])]
    assert (trainer.episode[[0, 2]] == 4).all()  # the others finished their 3 episodes
    for p in trainer.agents["pursuer"].critic.parameters():
        assert torch.isfinite(p).all()  # learner 1 was put back to its last finite parameters


def test_absurd_learning_rate_diverges_with_finite_checkpoints(tmp_path, small_overrides):
    cfg = compose(["method.critic_lr_start=1e6", "train.episodes=3", "learners=2",
                   *small_overrides])
    with pytest.raises(AllLearnersDiverged, match="all 2 learners diverged"):
        run(cfg, tmp_path)
    for name in ("last.pt", "best.pt"):
        state = torch.load(tmp_path / name, weights_only=True)["trainer"]
        assert state["counters"]["frozen"].all()
        for name, value in state["agents"]["pursuer"].items():
            if name.startswith(("actor.", "critic.")):
                assert torch.isfinite(value.double()).all(), name
        assert {d["learner"] for d in state["divergences"]} == {0, 1}
    results = read_results(tmp_path)  # written, and it says so
    assert (results["status"], results["completed_episodes"]) == ("diverged", 0)
    assert all(v is None for r in results["evaluation"] if r["pursuer"] == "learned" for v in r["capture_time_s"])


def test_training_starts_are_64_and_exclude_the_evaluation_starts():
    starts = training_starts(8, 10.0)
    assert len(starts) == 64 and len({tuple(s) for s in starts}) == 64
    assert min(math.hypot(*s) for s in starts) == pytest.approx(math.hypot(1.25, 1.25))
    evaluation = {start for starts in paper.EVALUATION_STARTS.values() for start in starts}
    assert not evaluation & {tuple(s) for s in starts}


def test_learning_rate_schedules_follow_eqs_38_39(small_overrides):
    trainer = Trainer(to_config(compose(["train.episodes=10", "learners=2", *small_overrides])))
    agent = trainer.agents["pursuer"]
    state = agent.begin_episode(agent.state(), torch.tensor([True, False]), torch.tensor([1, 10]))
    torch.testing.assert_close(state["critic_lr"], torch.tensor([0.1 - 0.09 * 0.1, 0.1 - 0.09 * 0.1],
                                                                dtype=torch.float64))  # learner 1: not masked
    state = agent.begin_episode(state, torch.tensor([True, True]), torch.tensor([1, 10]))
    torch.testing.assert_close(state["critic_lr"], torch.tensor([0.1 - 0.09 * 0.1, 0.01], dtype=torch.float64))
    torch.testing.assert_close(state["actor_lr"], torch.tensor([0.01 - 0.009 * 0.1, 0.001], dtype=torch.float64))
    before = agent.critic_lr.clone()
    agent.begin_episode(agent.state(), torch.tensor([True, True]), torch.tensor([5, 5]))
    assert torch.equal(agent.critic_lr, before)  # pure: the agent's own state is untouched


@pytest.mark.learning
def test_qlfis_learns_case_1_within_10_percent_of_classical(tmp_path):
    """Case 1, 8 learners, 300 episodes, compiled (~25 s here: a reduced budget).

    Why 300: from K = 0 the learners capture in nearly every episode after ~25 episodes, and by episode ~200 the
    best controller kept by the periodic evaluation (every 10 episodes, on training starts) is within a few
    percent of classical for most seeds; with the learning rates of eqs. (38)-(39) compressed into 300 episodes,
    150 was measured to sit on the 10 % line at (-6, 7) (10.65 s against 10.56) and 300 leaves a margin
    (measured: 10.3, 10.9, 4.6, 8.6 s against limits 10.56, 11.44, 4.95, 9.35).  The median over 8 learners is
    robust to the seeds that do worse.
    """
    results = run(compose(["learners=8", "train.episodes=300", "eval.every=10", "train.progress=false",
                           "train.compile=true"]), tmp_path)
    for row in results["evaluation"]:
        if row["pursuer"] == "learned" and row["controller"] == "best":
            start = tuple(row["evader_start"])
            times = [t if t is not None else math.inf for t in row["capture_time_s"]]
            assert np.median(times) <= 1.10 * TABLE_II[start], (start, row["capture_time_s"])


@pytest.mark.parametrize("launcher", ["joblib", pytest.param("submitit_local", marks=pytest.mark.slow)])
def test_sweeps_run_unchanged_with_the_local_launchers(tmp_path, launcher):
    sweep = tmp_path / "sweep"
    proc = run_train_py(["-m", "seed=0,1", f"hydra/launcher={launcher}", "method=classical",
                         f"hydra.sweep.dir={sweep}"], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for job in ("0", "1"):
        results = read_results(sweep / job)
        assert results["seed"] == int(job)
        assert [r["capture_time_s"][0] for r in results["evaluation"]] == list(TABLE_II.values())
