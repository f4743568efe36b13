"""§8's future work: the evader that sees the distance (game=case3_distance) and the report's section on it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from conftest import compose

from fuzzytorch.games import ClassicalEvader, PursuitEvasion, capture_times, classical_policies
from fuzzytorch.report import write_report
from fuzzytorch.report.evader import is_evader_experiment, turned
from fuzzytorch.report.runs import collect
from fuzzytorch.training import Trainer, run, to_config


def straight(n: int, heading: float, start=(0.0, 0.0), speed: float = 0.1) -> np.ndarray:
    t = np.arange(n + 1)[:, None]
    return np.asarray(start) + speed * t * np.array([math.cos(heading), math.sin(heading)])


def test_a_turn_counts_only_while_the_pursuer_is_near():
    evader = np.concatenate([straight(10, 0.0), straight(10, math.pi / 2, start=(1.0, 0.0))[1:]])  # 90° at t = 10
    far_pursuer = evader + np.array([5.0, 0.0])
    near_pursuer = evader - np.array([0.5, 0.0])
    assert not turned(far_pursuer, evader, radius=1.1)  # the turn happens, but far from the pursuer
    assert turned(near_pursuer, evader, radius=1.1)
    assert not turned(near_pursuer[:11], evader[:11], radius=1.1)  # straight while near: no turn
    # a finished game holds its last position: no heading there
    held = np.concatenate([straight(10, 0.0), np.repeat(straight(10, 0.0)[-1:], 5, axis=0)])
    assert not turned(held - np.array([0.3, 0.0]), held, radius=1.1)


def test_the_turning_evader_of_eqs_44_46_turns_and_the_los_evader_does_not():
    game = PursuitEvasion(case=3)
    pursuer, los = classical_policies(game)
    turning = ClassicalEvader(case=2, max_steer=game.evader_max_steer, turn_distance=game.turn_distance)
    starts = [(-6.0, 7.0), (3.0, -8.0)]
    radius = 2 * game.turn_distance
    for evader, expected in ((los, False), (turning, True)):
        _, paths = capture_times(game, pursuer, evader, starts, return_paths=True)
        assert turned(paths.pursuer.numpy(), paths.evader.numpy(), radius).tolist() == [expected] * 2


def test_the_evader_of_case3_distance_sees_the_distance_and_the_pursuer_does_not():
    trainer = Trainer(to_config(compose(["game=case3_distance", "learners=2"])))
    evader, pursuer = trainer.agents["evader"], trainer.agents["pursuer"]
    assert (evader.actor.in_features, evader.critic.in_features) == (3, 4)  # (δ, δ̇, D) and (δ, δ̇, D, a)
    assert (pursuer.actor.in_features, pursuer.critic.in_features) == (2, 3)
    assert evader.actor.input_names == ["delta", "delta_dot", "D"]
    d = trainer.game.turn_distance
    torch.testing.assert_close(evader.state()["actor.antecedent.centers"][0, 2],
                               torch.tensor([0.0, d, 2 * d], dtype=torch.float64))
    alone = Trainer(to_config(compose(["game=case3_distance", "game.learners=evader", "learners=2"])))
    assert alone.learning == ["evader"] and alone.agents["evader"].actor.in_features == 3


@pytest.fixture(scope="module")
def evader_sweep(tmp_path_factory):
    """A short case3_distance run (evader alone against the classical pursuer) and a short case-3 run."""
    root = tmp_path_factory.mktemp("sweep")
    small = ["learners=2", "train.episodes=4", "game.max_steps=100", "eval.every=2", "train.compile=false",
             "train.progress=false"]
    run(compose(["game=case3_distance", "game.learners=evader", *small]), root / "distance")
    run(compose(["game=case3", *small]), root / "case3")
    return root


@pytest.mark.slow  # 14 s: five runs and a report
def test_the_evader_experiment_has_its_own_section_and_is_not_pooled_with_case_3(evader_sweep):
    runs = {r.path.name: r for r in collect(evader_sweep)}
    assert is_evader_experiment(runs["distance"]) and not is_evader_experiment(runs["case3"])
    assert json.loads((evader_sweep / "distance" / "results.json").read_text())["game"] == "case3_distance"
    text = write_report(evader_sweep, evader_sweep / "report").read_text()
    section = text.split("## The evader that learns when to turn (§8)")[1].split("\n## ")[0]
    assert "qlfis, evader with D, trained against the classical pursuer" in section
    assert (evader_sweep / "report" / "evader_turns_0.png").exists()
    assert "1 finished run(s) and 1 of the evader experiment" in text
    assert "case 3 / QLFIS (2 runs)" not in text and "Pooled" not in text  # the case-3 tables hold one run
