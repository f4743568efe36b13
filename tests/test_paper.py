"""The paper's numbers live in one module (fuzzytorch.paper), and the library's defaults are the paper's."""

from __future__ import annotations

import dataclasses

import pytest
from conftest import compose

from fuzzytorch import paper
from fuzzytorch.agents import DaiConfig, QLearningConfig, QLFISConfig
from fuzzytorch.games import PursuitEvasion, capture_times, classical_policies
from fuzzytorch.training import to_config
from fuzzytorch.training.loop import training_starts


def test_game_defaults_are_section_6_1():
    game = PursuitEvasion(case=1)
    assert {k: getattr(game, k) for k in paper.GAME} == paper.GAME
    composed = to_config(compose())
    assert {k: getattr(composed.game, k) for k in paper.GAME} == paper.GAME  # conf/ keeps them


@pytest.mark.parametrize(("schema", "values"), [(QLFISConfig, paper.QLFIS), (QLearningConfig, paper.QLEARNING),
                                                (DaiConfig, paper.DAI)])
def test_method_defaults_are_section_6(schema, values):
    defaults = schema()
    assert {k: getattr(defaults, k) for k in values} == values
    composed = to_config(compose([f"method={defaults.name}"])).method
    assert dataclasses.asdict(composed) == dataclasses.asdict(defaults)  # the yaml changes no default


def test_training_budget_and_starts_are_section_6():
    cfg = to_config(compose())
    assert cfg.train.episodes == paper.EPISODES
    assert len(training_starts(cfg.train.start_grid, cfg.train.start_extent)) == paper.TRAINING_STARTS


@pytest.mark.parametrize("case", [1, 2, 3])
def test_the_default_evaluation_starts_are_the_papers(case):
    cfg = to_config(compose([f"game=case{case}", "method=classical"]))
    assert [tuple(p) for p in cfg.evaluation_positions()] == paper.EVALUATION_STARTS[case]


def test_case_1_classical_row_is_table_ii():
    game = PursuitEvasion(case=1)
    reference = paper.CAPTURE_TIMES[1]["classical"]
    assert capture_times(game, *classical_policies(game), list(reference)) == list(reference.values())
