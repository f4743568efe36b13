"""Roles stacked in one agent's call (a game's ``role_groups``, the multi-pursuer game's pursuers): each keeps its
own state and random stream, and the stacked tick plays the per-role tick's numbers."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from conftest import compose
from torch.utils._pytree import tree_flatten

from fuzzytorch import rng
from fuzzytorch.agents.base import Agent
from fuzzytorch.training import Trainer, to_config
from fuzzytorch.training.tick import Tick

MULTI = ["game=multi_pursuer", "game.frame=line_of_sight", "method.n_mfs=[3,7]", "eval.every=0",
         "train.progress=false"]


pytestmark = pytest.mark.usefixtures("one_thread")


class Grouped:
    """A game with other role groups."""

    def __init__(self, game, groups):
        self.game, self.role_groups = game, groups

    def __getattr__(self, name):
        return getattr(self.game, name)


def trainer(*overrides: str) -> Trainer:
    return Trainer(to_config(compose([*MULTI, *overrides])))


def test_a_tensor_of_streams_draws_each_elements_int_stream():
    keys, steps = rng.learner_keys(3, 4).repeat(3), torch.arange(12) * 7
    streams = torch.tensor([1, 101, 2101]).repeat_interleave(4)
    for draw in (rng.normal, rng.uniform, rng.random_bits):
        together = draw(keys, streams, steps)
        for i, stream in enumerate((1, 101, 2101)):
            assert torch.equal(together[4 * i:4 * i + 4], draw(keys[:4], stream, steps[4 * i:4 * i + 4]))


def test_the_pursuers_are_one_unit_of_the_tick_and_the_evader_its_own():
    t = trainer("game.pursuers=4", "learners=2", "train.compile=false")
    units = [(group, type(agent).__name__, agent.learners) for group, agent in t.tick_function.units]
    assert units == [(("pursuer_0", "pursuer_1", "pursuer_2", "pursuer_3"), "FACLAgent", 8),
                     (("evader",), "ClassicalAgent", 2)]
    shell = t.tick_function.units[0][1]
    expected = [rng.role_stream(f"pursuer_{i}", roles=t.roles) for i in range(4)]
    assert shell.stream.tolist() == [s for s in expected for _ in range(2)]  # lane i·L + k: pursuer i's stream
    assert expected == [1, 101, 201, 301]
    assert [group for group, _ in Tick(t.game, t.agents, stack=False).units] == [(role,) for role in t.roles]


def test_the_engines_share_key_names_which_roles_one_call_serves():
    """The share key (what the process's chunks are looked up by, and the package cache's key is made from)
    names the tick's units, so a per-role tick of the same configuration differs from the stacked one."""
    from fuzzytorch.training.engine import Engine

    t = trainer("game.pursuers=2", "learners=2", "train.compile=false")
    per_role = Tick(t.game, t.agents, return_role=t.return_role, stack=False)
    stacked, alone = (Engine(tick, 2, compile=False, share="same settings") for tick in (t.tick_function, per_role))
    assert stacked.share != alone.share
    assert stacked.share[-1] == (("pursuer_0", "pursuer_1"), ("evader",))


def test_a_group_in_another_order_than_the_roles_returns_the_states_in_the_games_order():
    """The packed carry pairs the tick's output with its input by structure: a group ordered unlike the roles
    must not hand pursuer 0's state back in pursuer 1's place."""
    t = trainer("game.pursuers=2", "learners=2", "train.compile=false")
    game = Grouped(t.game, (("pursuer_1", "pursuer_0"),))
    tick = Tick(game, t.agents, return_role=t.return_role)
    assert tick.units[0][0] == ("pursuer_1", "pursuer_0")
    per_role = Tick(game, t.agents, return_role=t.return_role, stack=False)
    a, b = tick(t.tick_state(), torch.tensor([True, True])), per_role(t.tick_state(), torch.tensor([True, True]))
    assert list(a.state.agents) == list(game.roles)
    assert tree_flatten(a)[1] == tree_flatten(b)[1]
    for x, y in zip(tree_flatten(a)[0], tree_flatten(b)[0], strict=True):
        assert torch.equal(x, y)


@pytest.mark.parametrize("groups", [(("pursuer_0", "pursuer_1"), ("pursuer_1",)), (("pursuer_0", "pursuer_9"),)])
def test_role_groups_that_overlap_or_name_no_role_are_refused(groups):
    t = trainer("game.pursuers=2", "learners=2", "train.compile=false")
    game = Grouped(t.game, groups)
    with pytest.raises(ValueError, match="role_groups must name roles of the game"):
        Tick(game, t.agents)


@pytest.mark.parametrize("method", [[], ["method=rgfacl"], ["method=qlfis", "method.n_mfs=3"]])
def test_stacked_ticks_play_the_per_role_ticks_numbers_bit_for_bit(method):
    """30 eager ticks of three learners (one inactive), n = 4, for every method the game takes: every leaf of the
    state and every mask the same."""
    t = trainer("game.pursuers=4", "learners=3", "train.compile=false", *method)
    assert len(t.tick_function.units) == 2
    stacked, per_role = t.tick_function, Tick(t.game, t.agents, return_role=t.return_role, stack=False)
    s, active = t.tick_state(), torch.tensor([True, False, True])
    for _ in range(30):
        a, b = stacked(s, active), per_role(s, active)
        for x, y in zip(tree_flatten(a)[0], tree_flatten(b)[0], strict=True):
            assert torch.equal(x, y)
        s = a.state
    assert torch.equal(s.steps, torch.tensor([30, 0, 30]))


def test_agents_of_different_settings_play_role_by_role():
    t = trainer("game.pursuers=2", "learners=2", "train.compile=false")
    a, b = t.agents["pursuer_0"], t.agents["pursuer_1"]
    assert a.stacked([a, b]) is not None
    b.cfg = dataclasses.replace(b.cfg, gamma=0.5)
    assert a.stacked([a, b]) is None
    assert [group for group, _ in Tick(t.game, t.agents).units] == [("pursuer_0",), ("pursuer_1",), ("evader",)]
    assert Agent(2).stacked([Agent(2), Agent(2)]) is None  # the default: never


def test_classical_pursuers_are_not_stacked():
    t = Trainer(to_config(compose(["game=multi_pursuer", "game.pursuers=3", "method=classical", "eval.every=0"])))
    assert [group for group, _ in t.tick_function.units] == [(role,) for role in t.roles]


@pytest.mark.slow
def test_a_compiled_stacked_batch_is_its_single_runs_and_the_eager_ticks():
    """n = 3, 17 learners on 32 lanes (96 pursuer lanes): learners 0 and 16 are their single compiled runs bit for
    bit, and the batch plays what the eager stacked engine plays, to float rounding."""
    short = ["game.pursuers=3", "train.episodes=3", "train.compile=true"]
    batch = trainer(*short, "learners=17", "seed=0")
    batch.train()
    assert batch.engine.compiled and batch.engine.lanes == 32
    from test_engine import assert_same_learner

    for k in (0, 16):
        single = trainer(*short, "learners=1", f"seed={k}")
        single.train()
        assert_same_learner(batch, k, single)
    eager = trainer(*short[:2], "learners=17", "seed=0", "train.compile=false")
    eager.train()
    for role in batch.learning:
        for name, value in eager.agents[role].state().items():
            torch.testing.assert_close(batch.agents[role].state()[name], value, rtol=1e-9, atol=1e-9)


def test_dai_whose_network_sees_fixed_features_is_never_stacked():
    agent = Trainer(to_config(compose(["game=case1", "method=dai", "learners=2", "train.compile=false"]))
                    ).agents["pursuer"]
    assert agent.stacked([agent, agent]) is None
    facl = trainer("game.pursuers=2", "learners=2", "train.compile=false").agents["pursuer_0"]
    assert facl.stacked([facl, facl]) is not None  # the base class's check does stack its own kind
