"""Values that used to pass composition and fail later (or never) are refused at composition, naming the key."""

from __future__ import annotations

import dataclasses
import re
import typing

import pytest
from conftest import ROOT, compose

from fuzzytorch.agents import METHODS
from fuzzytorch.training import run, to_config
from fuzzytorch.training.config import GameConfig, TrainConfig


def _float_fields(schema: type) -> list[str]:
    hints = typing.get_type_hints(schema)
    return [f.name for f in dataclasses.fields(schema) if hints[f.name] is float]


CONF_METHODS = sorted(p.stem for p in (ROOT / "conf" / "method").glob("*.yaml"))  # not those tests register
FLOAT_KEYS = [
    *([f"method={name}", f"method.{key}"] for name in CONF_METHODS for key in _float_fields(METHODS[name].schema)),
    *(["method=qlfis", f"game.{key}"] for key in _float_fields(GameConfig)),
    *(["method=qlfis", f"train.{key}"] for key in _float_fields(TrainConfig)),
]


def test_every_method_schema_is_covered():
    assert {group for group, _ in FLOAT_KEYS} >= {f"method={name}" for name in ("qlfis", "qlearning", "dai")}
    keys = {key for _, key in FLOAT_KEYS}
    assert {"method.critic_lr_start", "method.exploration_std", "method.delta_range", "method.mf_overlap",
            "method.initial_consequents", "method.init_std", "method.initial_q", "train.start_extent",
            "game.capture_radius"} <= keys


@pytest.mark.parametrize("value", ["inf", "-inf", "nan"])
@pytest.mark.parametrize(("group", "key"), FLOAT_KEYS)
def test_non_finite_numbers_fail_at_composition_naming_the_key(group, key, value):
    with pytest.raises(ValueError, match=rf"^{re.escape(key)} must .*, got -?(inf|nan)$"):
        to_config(compose([group, f"{key}={value}"]))


@pytest.mark.parametrize(("overrides", "message"), [
    (["game.learners=both"], "game.learners must be 'pursuer' or 'evader' (one player learns in case 1; both learn "
                             "in game=case3), got 'both'"),
    (["game=case2", "game.learners=both"], "one player learns in case 2"),
    (["game=case3", "game.learners=pursuer"], "game.learners must be 'both' or 'evader' (case 3 is the game in "
                                              "which both players learn; 'evader': the evader alone, against the "
                                              "classical pursuer), got 'pursuer'"),
    (["game=case3_distance", "game.distance_input=[pursuer,evader]", "game.learners=evader"],
     "game.distance_input lists the roles that learn with the distance as an input, a subset of ['evader'] "
     "(game.learners=evader), got 'pursuer'"),
    (["game=case3_distance", "method=dai"], "game.distance_input=['evader'] needs a method whose actor can take the "
                                            "distance as an input, one of ['facl', 'qlfis', 'qlfis_robust', "
                                            "'rgfacl']; got method=dai"),
    (["game=case3_distance", "game.distance_range=0"], "game.distance_range must be in (0, inf], got 0"),
])
def test_the_learning_roles_must_fit_the_case(overrides, message):
    with pytest.raises(ValueError) as info:
        to_config(compose(overrides))
    assert message in str(info.value)


@pytest.mark.parametrize("overrides", [["game=case1"], ["game=case2", "game.learners=evader"], ["game=case3"]])
def test_the_roles_the_cases_allow_compose(overrides):
    to_config(compose(overrides))


@pytest.mark.parametrize(("override", "message"), [
    ("eval.positions=[[0,0]]", "eval.positions must be farther than the capture radius (0.1 m) from the pursuer's "
                               "start (0, 0), got [0, 0]"),
    ("eval.positions=[[-6,7],[0.05,-0.05]]", "got [0.05, -0.05]"),
    ("eval.select_positions=[[0.1,0]]", "eval.select_positions must be farther than the capture radius"),
])
def test_no_start_lies_within_the_capture_radius(override, message):
    with pytest.raises(ValueError) as info:
        to_config(compose([override]))
    assert message in str(info.value)


def test_starts_just_outside_the_capture_radius_compose():
    cfg = to_config(compose(["eval.positions=[[0.11,0]]"]))
    assert cfg.eval.positions == [[0.11, 0.0]]


def test_without_periodic_evaluation_there_is_no_best_controller(tmp_path, capsys):
    results = run(compose(["train.episodes=2", "learners=2", "game.max_steps=100", "eval.every=0",
                           "train.progress=false"]), tmp_path)
    assert {r["controller"] for r in results["evaluation"]} == {"final"}  # not the untrained actor as "best"
    assert not (tmp_path / "best.pt").exists() and (tmp_path / "last.pt").exists()
    table = capsys.readouterr().out
    assert "learned P vs classical E (final)" in table and "(best)" not in table
