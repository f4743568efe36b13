"""``method=ppo`` and ``method=sac``: Stable-Baselines3 behind the library's run, starts, selection and results.

The SB3 tests skip when it is not installed (``pip install -e ".[sb3]"``); the dispatch, the schemas and the base
install's independence from SB3 are tested always.
"""

from __future__ import annotations

import inspect
import json
import subprocess
import sys
import tempfile
from dataclasses import dataclass

import numpy as np
import pytest
import torch
from conftest import ROOT, compose

from fuzzytorch.agents import METHODS, Method, NetworkPolicyAgent, PPOConfig, SACConfig
from fuzzytorch.training import load_trainer, run, to_config
from fuzzytorch.training.config import Config, TrainConfig
from fuzzytorch.training.loop import Trainer, selection_scores

RESULT_KEYS = {"game", "method", "seed", "learners", "episodes", "completed_episodes", "status", "learning_time_s",
               "compile_time_s", "steps", "evaluation", "diverged"}
# A short game and a small PPO rollout, so that a few episodes train the model a few times.
TINY_PPO = ["method=ppo", "game.max_steps=100", "train.episodes=6", "eval.every=2", "train.progress=false",
            "method.n_steps=128", "method.batch_size=32", "method.n_epochs=2"]


# ---------------------------------------------------------------------------------------------- without SB3
def test_the_base_install_does_not_import_sb3():
    code = ("import sys, fuzzytorch, fuzzytorch.agents, fuzzytorch.training, fuzzytorch.report; "
            "from fuzzytorch.training import to_config; "
            "assert 'stable_baselines3' not in sys.modules, 'imported'")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_run_hands_a_method_with_a_runner_its_config_and_directory(tmp_path, monkeypatch):
    @dataclass
    class EchoConfig:
        name: str = "echo"

    calls = []

    def runner(cfg, out_dir):
        calls.append((cfg, out_dir))
        return {"ran": cfg.method.name}

    monkeypatch.setitem(METHODS, "echo", Method(EchoConfig, None, runner))
    cfg = Config(method=EchoConfig(), learners=3)
    assert run(cfg, str(tmp_path)) == {"ran": "echo"}
    assert calls == [(cfg, tmp_path)] and list(tmp_path.iterdir()) == []  # the trainer's run never started


@pytest.mark.parametrize(("overrides", "message"), [
    (["game=case3"], "game.learners=pursuer or evader"),
    (["train.stop_after=2", "train.episodes=4"], "cannot be paused or resumed"),
])
@pytest.mark.parametrize("method", ["ppo", "sac"])
def test_what_sb3_cannot_run_is_refused_before_anything_runs(tmp_path, method, overrides, message):
    with pytest.raises(ValueError, match=message):
        run(compose([f"method={method}", *overrides]), tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_without_sb3_the_run_says_how_to_install_it(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # as if not installed
    monkeypatch.delitem(sys.modules, "fuzzytorch.training.sb3", raising=False)
    with pytest.raises(ModuleNotFoundError, match=r'method=ppo needs Stable-Baselines3: pip install -e "\.\[sb3\]"'):
        run(compose(["method=ppo"]), tmp_path)


BAD = [
    ("method=ppo", "method.n_steps=1", "method.n_steps must be in [2, inf], got 1"),
    ("method=ppo", "method.learning_rate=0", "method.learning_rate must be in (0, inf], got 0.0"),
    ("method=ppo", "method.gamma=1.5", "method.gamma must be in [0, 1], got 1.5"),
    ("method=ppo", "method.net_arch=[]", "method.net_arch must be a non-empty list of layer sizes >= 1, got []"),
    ("method=sac", "method.tau=0", "method.tau must be in (0, 1], got 0.0"),
    ("method=sac", "method.train_freq=0", "method.train_freq must be in [1, inf], got 0"),
    ("method=sac", "method.net_arch=[64,0]", "method.net_arch must be a non-empty list of layer sizes >= 1"),
]


@pytest.mark.parametrize(("method", "override", "message"), BAD)
def test_bad_values_fail_at_composition_naming_the_key(method, override, message):
    with pytest.raises(ValueError) as info:
        to_config(compose([method, override]))
    assert message in str(info.value)


def test_the_batched_network_is_each_learners_own_mlp():
    agent = NetworkPolicyAgent(PPOConfig(net_arch=[8, 5]), 3, torch.zeros(3), max_steer=0.5, episodes=1)
    assert [tuple(p.shape) for p in agent.network.parameters()] == [(3, 8, 4), (3, 8), (3, 5, 8), (3, 5), (3, 1, 5),
                                                                    (3, 1)]
    gen = torch.Generator().manual_seed(0)
    layers = [[torch.nn.Linear(a, b) for a, b in ((4, 8), (8, 5), (5, 1))] for _ in range(3)]
    for k, net in enumerate(layers):
        for layer in net:
            torch.nn.init.normal_(layer.weight, generator=gen)
        agent.set_learner(k, net)
    obs = torch.randn(3, 7, 4, dtype=torch.float64, generator=gen)
    out = agent.greedy(agent.state(), obs)
    assert out.shape == (3, 7) and out.dtype == torch.float64
    for k, net in enumerate(layers):
        x = obs[k].float()
        for layer in net[:-1]:
            x = torch.tanh(layer(x))
        expected = net[-1](x).squeeze(-1).clamp(-0.5, 0.5).double()
        torch.testing.assert_close(out[k], expected, rtol=0, atol=1e-6)
    assert (out.abs() == 0.5).any() and (out.abs() < 0.5).any()  # clipped where the mean leaves the limit
    assert set(agent.controller()) == {f"network.{kind}_{i}" for kind in ("weight", "bias") for i in range(3)}


# ---------------------------------------------------------------------------------------------- with SB3
@pytest.fixture
def sb3():
    return pytest.importorskip("stable_baselines3")


def test_the_defaults_are_sb3s(sb3):
    for schema, algorithm, net_arch in ((PPOConfig, sb3.PPO, [64, 64]), (SACConfig, sb3.SAC, [256, 256])):
        defaults = inspect.signature(algorithm.__init__).parameters
        kwargs = schema().sb3_kwargs()
        assert kwargs.pop("policy_kwargs") == {"net_arch": net_arch}
        assert kwargs == {k: defaults[k].default for k in kwargs}, schema.__name__


@pytest.mark.parametrize("method", ["ppo", "sac"])
def test_the_agent_acts_as_sb3s_deterministic_predict(sb3, method):
    """The agent's greedy action is ``model.predict(obs, deterministic=True)`` (clipped mean for PPO, scaled tanh for
    SAC), for weights large enough that both the limits and the inside of the range are hit."""
    from fuzzytorch.games.envs import PursuitEvasionEnv
    from fuzzytorch.training.sb3 import ALGORITHMS, policy_layers

    for role, limit in (("pursuer", 0.5), ("evader", 1.0)):
        model = ALGORITHMS[method]("MlpPolicy", PursuitEvasionEnv(player=role), seed=3, device="cpu")
        with torch.no_grad():  # PPO's output layer starts at a gain of 0.01: scale it up to the limits
            policy_layers(model)[-1].weight.mul_({"ppo": 300.0, "sac": 5.0}[method])
        agent = NetworkPolicyAgent(to_config(compose([f"method={method}"])).method, 2, torch.zeros(2), limit, 1)
        agent.set_learner(1, policy_layers(model))
        gen = torch.Generator().manual_seed(1)
        obs = torch.cat([torch.rand(50, 2, generator=gen) * 6 - 3, torch.rand(50, 2, generator=gen) * 15], -1)
        expected, _ = model.predict(obs.numpy().astype(np.float32), deterministic=True)
        ours = agent.greedy(agent.state(), obs.double().expand(2, 50, 4))[1]
        np.testing.assert_allclose(ours.numpy(), expected[:, 0], rtol=0, atol=2e-6)
        assert (np.abs(expected) >= 0.95 * limit).any() and (np.abs(expected) < 0.5 * limit).any()


def test_each_learner_plays_its_trainers_training_starts(sb3):
    from fuzzytorch.training.sb3 import learner_starts, make_env

    cfg = Config(train=TrainConfig(episodes=5), learners=3, seed=2)
    trainer = Trainer(cfg)
    starts = learner_starts(trainer)
    assert len(starts) == 3 and all(len(s) == 6 for s in starts)  # E + 1: SB3 resets once more at the end
    for e in range(1, 7):
        drawn = trainer._starts_for(torch.full((3,), e)).tolist()
        assert [starts[k][e - 1] for k in range(3)] == [tuple(d) for d in drawn]
    env = make_env(cfg, "pursuer", starts[1])
    seen = [env.reset()[1]["evader_start"] for _ in range(3)]
    assert seen == starts[1][:3]


def test_ppo_run_writes_the_trainers_results_and_learner_k_is_seed_plus_k(sb3, tmp_path, monkeypatch):
    elsewhere = tmp_path / "system_tmp"  # SB3's default logger would make a folder here on every learn
    elsewhere.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(elsewhere))
    results = run(compose([*TINY_PPO, "learners=2", "seed=4"]), tmp_path / "batch")
    assert list(elsewhere.glob("SB3-*")) == []  # the run writes into its directory only (torch keeps its caches there)
    assert set(results) == RESULT_KEYS
    assert (results["method"], results["learners"], results["episodes"]) == ("ppo", 2, 6)
    learned = [r for r in results["evaluation"] if r["pursuer"] == "learned"]
    assert len(learned) == 8 and {r["controller"] for r in learned} == {"final", "best"}
    assert all(len(r["capture_time_s"]) == 2 for r in learned)
    assert (tmp_path / "batch" / "sb3" / "learner_1.zip").exists()

    # the records and the selection are the trainer's: the checkpoint rebuilds the run
    last, best = load_trainer(tmp_path / "batch" / "last.pt"), load_trainer(tmp_path / "batch" / "best.pt")
    assert last.lengths.shape == (2, 6) and (last.lengths > 0).all() and results["steps"] == last.lengths.sum()
    np.testing.assert_array_equal(last.capture_step >= 0, (last.lengths < 100) & (last.lengths > 0))
    assert [r["episode"] for r in last.eval_history] == [2, 4, 6]
    scores = np.array([r["pursuer"] for r in last.eval_history])  # (rounds, L)
    np.testing.assert_array_equal(last.best_score["pursuer"], scores.min(0))
    rescored = selection_scores(best.game, best.evaluate({"pursuer": best.agents["pursuer"].policy()},
                                                         best.select_positions), "pursuer")
    np.testing.assert_allclose(rescored, scores.min(0), rtol=0, atol=1e-9)  # the best kept is the one that scored
    finals = [r["capture_time_s"] for r in learned if r["controller"] == "final"]
    assert finals == [row for row in np.array(last.evaluate({"pursuer": last.agents["pursuer"].policy()},
                                                            last.cfg.evaluation_positions()), dtype=object).T.tolist()]
    assert not torch.equal(last.agents["pursuer"].network.weight_0[0], last.agents["pursuer"].network.weight_0[1])

    single = run(compose([*TINY_PPO, "learners=1", "seed=5"]), tmp_path / "single")
    for r_batch, r_single in zip(learned, [r for r in single["evaluation"] if r["pursuer"] == "learned"], strict=True):
        assert r_batch["capture_time_s"][1] == r_single["capture_time_s"][0]
    alone = load_trainer(tmp_path / "single" / "last.pt")
    np.testing.assert_array_equal(last.lengths[1], alone.lengths[0])
    for name, value in alone.agents["pursuer"].state().items():
        torch.testing.assert_close(last.agents["pursuer"].state()[name][1:], value, rtol=0, atol=0)


@pytest.mark.slow  # (PPO runs through the same runner in the default run)
def test_sac_trains_an_evader_and_the_report_puts_both_beside_a_fuzzy_method(sb3, tmp_path):
    from fuzzytorch.report import write_report

    sac = run(compose(["method=sac", "game.learners=evader", "game.max_steps=60", "train.episodes=3", "eval.every=1",
                       "train.progress=false", "method.learning_starts=30", "method.batch_size=16",
                       "method.net_arch=[16,16]", "learners=1"]), tmp_path / "sweep" / "sac")
    records = torch.load(tmp_path / "sweep" / "sac" / "last.pt", weights_only=True)["trainer"]["records"]
    assert sac["method"] == "sac" and sac["steps"] == records["lengths"].sum() > 0
    assert ((records["lengths"] > 0) & (records["lengths"] <= 60)).all() and records["lengths"].shape == (1, 3)
    evaluated = {(r["pursuer"], r["evader"]) for r in sac["evaluation"]}
    assert evaluated == {("classical", "learned"), ("classical", "classical")}
    run(compose([*TINY_PPO, "learners=1"]), tmp_path / "sweep" / "ppo")
    run(compose(["method=facl", "train.episodes=2", "game.max_steps=100", "train.progress=false", "learners=1"]),
        tmp_path / "sweep" / "facl")
    report = write_report(tmp_path / "sweep", tmp_path / "report").read_text()
    for method in ("ppo", "sac", "facl"):
        assert f"| {method} |" in report, method
    assert json.loads((tmp_path / "sweep" / "sac" / "results.json").read_text()) == sac
