"""The numpy yardstick of benchmarks/ computes the library's QLFIS: same updates, trajectories and selection."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from fuzzytorch.training import Trainer
from fuzzytorch.training.config import Config, EvalConfig, GameConfig, TrainConfig

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from numpy_qlfis import NumpyQLFIS

MAX_STEPS, TICKS = 100, 350  # three and a half episodes: resets, schedules and trace resets are exercised


pytestmark = pytest.mark.usefixtures("one_thread")


def library_after(case: int, ticks: int) -> Trainer:
    cfg = Config(game=GameConfig(name=f"case{case}", case=case, max_steps=MAX_STEPS),
                 train=TrainConfig(episodes=1000, progress=False), eval=EvalConfig(every=0))
    trainer = Trainer(cfg)
    while trainer.total_steps() < ticks:
        trainer.tick()
    return trainer


@pytest.mark.parametrize("case", [1, 2])
def test_the_yardstick_makes_the_library_updates(case):
    trainer = library_after(case, TICKS)
    yardstick = NumpyQLFIS(case=case, episodes=1000, eval_every=0, max_steps=MAX_STEPS)
    records = yardstick.train(max_steps=TICKS)
    assert records.steps == TICKS
    agent = trainer.agents["pursuer"]
    pairs = {
        "actor centers": (agent.actor.antecedent.centers[0], yardstick.actor.centers),
        "actor sigmas": (agent.actor.antecedent.sigmas[0], yardstick.actor.sigmas),
        "actor consequents": (agent.actor.consequents[0, :, 0], yardstick.actor.consequents),
        "critic centers": (agent.critic.antecedent.centers[0], yardstick.critic.centers),
        "critic sigmas": (agent.critic.antecedent.sigmas[0], yardstick.critic.sigmas),
        "critic consequents": (agent.critic.consequents[0, :, 0], yardstick.critic.consequents),
    }
    assert np.abs(yardstick.actor.consequents).max() > 1e-3  # the actor did learn
    for name, (library, numpy_value) in pairs.items():
        np.testing.assert_allclose(numpy_value, library.detach().numpy(), rtol=0, atol=1e-9, err_msg=name)
    traces = agent.critic_trace
    for library, trace in zip((traces.antecedent.centers, traces.antecedent.sigmas, traces.consequents),
                              yardstick.critic.traces, strict=True):
        np.testing.assert_allclose(trace, library[0].reshape(trace.shape).numpy(), rtol=0, atol=1e-9)
    done = int(trainer.episode[0]) - 1
    assert done == 3
    np.testing.assert_array_equal(records.lengths[:done], trainer.lengths[0, :done])
    np.testing.assert_array_equal(records.capture_step[:done], trainer.capture_step[0, :done])
    np.testing.assert_allclose(records.returns[:done], trainer.returns[0, :done], rtol=0, atol=1e-9)
    np.testing.assert_allclose(records.td_abs[:done], trainer.td_abs[0, :done], rtol=0, atol=1e-9)


def test_the_yardstick_selection_games_score_as_the_library():
    trainer = library_after(1, TICKS)
    yardstick = NumpyQLFIS(case=1, episodes=1000, eval_every=0, max_steps=MAX_STEPS)
    yardstick.train(max_steps=TICKS)
    agent = trainer.agents["pursuer"]
    expected = trainer.selection_scores("pursuer", agent.controller())
    assert yardstick.selection_score() == pytest.approx(float(expected[0]), abs=1e-9)
