"""train.py on games other than the two cars: the classic-control games in torch and any Gymnasium env, scored in
Gymnasium's own env (results.json's final_returns, best_returns), with TensorBoard's episodic return."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from conftest import compose
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from fuzzytorch.training import run, to_config

SHORT = ["learners=2", "train.episodes=2", "train.compile=false", "train.progress=false", "eval.every=1",
         "eval.select_starts=2", "eval.final_episodes=2", "game.max_steps=15"]


def test_a_game_yaml_chooses_its_method_and_a_command_line_method_wins():
    """Each game's yaml names its default method; conf/tuning/<game>_<method>.yaml holds the settings and budget the
    game gives that method, and only that method (a method without one keeps its own defaults)."""
    def chosen(overrides: list[str]) -> tuple:
        cfg = to_config(compose(overrides))
        m = cfg.method
        return m.name, m.n_mfs, getattr(m, "exploration_std", None), m.gamma, getattr(m, "symmetry", None), \
            cfg.train.episodes

    assert chosen(["game=pendulum"]) == ("qlfis_robust", 3, 1.0, 0.99, "actor", 1000)
    assert chosen(["game=mountain_car_continuous"]) == ("qlfis_robust", 5, 0.5, 0.99, "none", 200)
    assert chosen(["game=cartpole"]) == ("fql", 5, None, 0.99, "q", 300)
    assert chosen(["game=pendulum", "method=facl"]) == ("facl", 3, 0.5, 0.98, None, 1000)
    assert chosen(["game=pendulum", "method=rgfacl", "method.gamma=0.9"]) == ("rgfacl", 3, 0.08, 0.9, None, 1000)
    assert chosen(["game=mountain_car_continuous", "method.n_mfs=4"])[:2] == ("qlfis_robust", 4)
    cfg = to_config(compose(["game=mountain_car_continuous", "method=qlfis_robust", "method.symmetry=none"]))
    assert cfg.method.name == "qlfis_robust" and cfg.game.name == "mountain_car_continuous"


@pytest.mark.parametrize(("overrides", "message"), [
    (["game=pendulum", "method=dai"], "method=dai plays the two-car game only; game=pendulum"),
    (["game=pendulum", "game.max_steps=0"], "game.max_steps must be in"),
    (["game=gymnasium", "game.id=NoSuchEnv-v9"], "game.id must be a registered Gymnasium id"),
    (["game=gymnasium", "game.id=Acrobot-v1", "method=facl"], "method=facl needs a continuous action"),
    (["game=pendulum", "eval.final_episodes=-1"], "eval.final_episodes must be in"),
    (["game=cartpole", "method=facl"], "method=facl needs a continuous action; game=cartpole has Discrete(n=2"),
    (["game=cartpole", "method=qlfis_robust"], "method=qlfis_robust needs a continuous action; game=cartpole"),
    (["game=cartpole", "method=dai"], "method=dai plays the two-car game only; game=cartpole (a discrete action) "
                                      "takes one of"),
    (["game=cartpole", "method=ppo"], "method=ppo plays the two-car game only; game=cartpole"),
    (["game=case1", "method=fql"], "method=fql needs a discrete action; game=case1 has Box(names=('steer',)"),
    (["game=gymnasium", "game.id=Pendulum-v1", "method=fql"], "method=fql needs a discrete action; game=gymnasium"),
    # a mirror-symmetric method on a game without a mirror: at composition, not when the agent is built
    (["game=gymnasium", "game.id=Pendulum-v1", "method=qlfis_robust"], "method.symmetry=actor needs a game with a "
                                                                        "mirror symmetry; game=gymnasium has none"),
    (["game=mountain_car_continuous", "method=qlfis_robust", "method.symmetry=actor"],
     "method.symmetry=actor needs a game with a mirror symmetry; game=mountain_car_continuous has none"),
])
def test_bad_settings_of_the_other_games_fail_at_composition(overrides, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        to_config(compose(overrides))


@pytest.mark.parametrize("game", [["game=pendulum"], ["game=pendulum", "method=rgfacl"],
                                  ["game=pendulum", "method.inputs=[theta,theta_dot]"],  # the angle, in Gymnasium too
                                  ["game=gymnasium", "game.id=Pendulum-v1"]])
def test_a_run_writes_gymnasiums_returns_of_the_final_and_best_controllers(tmp_path, game):
    results = run(compose([*game, *SHORT]), tmp_path)
    assert results["status"] == "finished" and results["steps"] == 2 * 2 * 15
    assert len(results["final_returns"]) == len(results["best_returns"]) == 2 and results["return_episodes"] == 2
    assert all(-16.3 * 15 <= r <= 0 for r in results["final_returns"])  # Pendulum's reward is in [-16.3, 0]
    assert json.loads((tmp_path / "results.json").read_text())["final_returns"] == results["final_returns"]
    events = EventAccumulator(str(tmp_path / "tensorboard"))
    events.Reload()
    assert [e.step for e in events.Scalars("charts/episodic_return")] == [1, 2]
    assert [e.step for e in events.Scalars("eval/episodic_return")] == [1, 2]
    from fuzzytorch.report.returns import median_learner, returns_report

    text = returns_report(tmp_path, tmp_path / "report", threshold=-100.0).read_text()
    k = median_learner(results["final_returns"])
    assert f"| final | {np.median(results['final_returns']):.1f} |" in text and f"median learner ({k}" in text
    assert (tmp_path / "report" / "policy.png").exists() and (tmp_path / "report" / "learning_curve.png").exists()


def test_train_py_plays_cartpole_with_fuzzy_q_learning_scored_by_gymnasium(tmp_path):
    """``game=cartpole`` builds fuzzy Q-learning from the game's spaces (4 inputs × 5 sets: 625 rules, 2 q-values
    each) and plays it through the engine; Gymnasium's own CartPole-v1 scores the greedy controllers."""
    from fuzzytorch.training.loop import Trainer

    cfg = to_config(compose(["game=cartpole", *SHORT]))
    agent = Trainer(cfg).agents["agent"]
    assert agent.fis.consequents.shape == (2, 625, 2) and agent.fis.input_names == ["x", "x_dot", "theta",
                                                                                     "theta_dot"]
    results = run(compose(["game=cartpole", *SHORT]), tmp_path)
    assert results["status"] == "finished" and results["method"] == "fql"
    # a reward of 1 a step: every return is a whole number of steps, at most the 15-step limit
    for returns in (results["final_returns"], results["best_returns"]):
        assert len(returns) == 2 and all(1 <= r <= 15 and 2 * r == int(2 * r) for r in returns)
    assert json.loads((tmp_path / "results.json").read_text())["final_returns"] == results["final_returns"]
    from fuzzytorch.report.returns import returns_report

    text = returns_report(tmp_path, tmp_path / "report", threshold=475.0).read_text()
    assert "| final |" in text and "0 of 2" in text and (tmp_path / "report" / "policy.png").exists()


@pytest.mark.slow
@pytest.mark.learning
@pytest.mark.parametrize(("game", "threshold", "passing"), [("pendulum", -200.0, None),
                                                            ("mountain_car_continuous", 90.0, 12)])
def test_train_py_meets_the_targets_on_the_continuous_games(tmp_path, game, threshold, passing):
    """``python train.py game=<game> learners=16`` (each game's default method and budget, compiled), scored by
    Gymnasium's own env: Pendulum-v1's median final return at least -200 (``passing`` None; measured with its 27
    rules: -179.1, 10 of 16 above -200), MountainCarContinuous-v0's final controllers at least 12 of 16 at 90
    (measured: 16 of 16, 94.0-94.7)."""
    results = run(compose([f"game={game}", "learners=16", "train.compile=true", "train.progress=false"]), tmp_path)
    final = results["final_returns"]
    assert len(final) == 16
    if passing is None:
        assert np.median(final) >= threshold
    else:
        assert sum(r >= threshold for r in final) >= passing


@pytest.mark.parametrize("overrides, inputs", [
    (["game=pendulum", "method=facl", "method.n_mfs=[3,7]"], r"3 for \['cos_theta', 'sin_theta', 'theta_dot'\] "
                                                             r"\(agent of game=pendulum\)"),
    (["game=case1", "method=facl", "method.n_mfs=[3,3,7]"], r"2 for \['delta', 'delta_dot'\] \(pursuer of "
                                                            r"game=case1\)"),
])
def test_a_list_of_set_counts_of_the_wrong_length_is_refused_at_composition(overrides, inputs):
    """``method.n_mfs`` as one count per input, on any game: refused when the config is composed (one line through
    train.py), not when the agent is built."""
    with pytest.raises(ValueError, match=r"method.n_mfs has one count per input: " + inputs + r", got \["):
        to_config(compose(overrides))
