"""The game protocol: the two-car game through it plays the rules' own numbers; fuzzy inputs from an observation
space; any Gymnasium env as a game; Gymnasium's own scoring of a controller."""

from __future__ import annotations

import doctest
import math

import gymnasium
import numpy as np
import pytest
import torch

import fuzzytorch.agents.inputs
import fuzzytorch.games.two_cars
from fuzzytorch import rng
from fuzzytorch.agents import FACLAgent, FACLConfig, QLFISConfig
from fuzzytorch.agents.actor_critic import configured_inputs, state_sets
from fuzzytorch.agents.inputs import even_sets, fuzzy_inputs
from fuzzytorch.games import PursuitEvasion, classical_policies
from fuzzytorch.games.protocol import Box, Discrete, Game, select
from fuzzytorch.games.two_cars import TwoCarGame
from fuzzytorch.games.vector import GymnasiumVectorGame
from fuzzytorch.training.scoring import gymnasium_returns, training_starts

F64 = torch.float64
STARTS = tuple(map(tuple, training_starts(8, 10.0)))


def _two_cars(case: int = 1, **kwargs) -> TwoCarGame:
    return TwoCarGame(PursuitEvasion(case=case), STARTS, **kwargs)


def _play(game, keys: torch.Tensor, ticks: int) -> list[torch.Tensor]:
    """Observations, rewards and ends of ``ticks`` ticks with the classical strategies, restarts by mask."""
    players = dict(zip(game.roles, classical_policies(game.rules), strict=True))
    episode = torch.ones_like(keys)
    state, seen = game.reset(keys, episode), []
    for _ in range(ticks):
        obs = game.observe(state)
        result = game.step(state, {role: players[role](obs[role]) for role in game.roles})
        done = result.terminated | result.truncated
        seen += [*obs.values(), *result.reward.values(), done]
        episode = episode + done.to(episode.dtype)
        state = select(done, game.reset(keys, episode), result.state)
    return seen


@pytest.mark.parametrize("case", [1, 2])
def test_the_two_car_game_through_the_protocol_plays_the_rules_numbers_exactly(case):
    game = _two_cars(case)
    assert isinstance(game, Game) and game.roles == ("pursuer", "evader")
    keys = rng.learner_keys(5, 3)
    starts = game.start_positions(keys, torch.ones(3, dtype=torch.int64))
    state, rules_state = game.reset(keys, torch.ones(3, dtype=torch.int64)), game.rules.initial_state(starts)
    pursuer, evader = classical_policies(game.rules)
    for _ in range(40):
        obs_p, obs_e = game.rules.observe_both(rules_state)
        obs = game.observe(state)
        assert torch.equal(obs["pursuer"], obs_p) and torch.equal(obs["evader"], obs_e)
        u = {"pursuer": pursuer(obs_p) + 0.3, "evader": evader(obs_e)}
        mine, theirs = game.step(state, u), game.rules.step(rules_state, u["pursuer"], u["evader"])
        assert torch.equal(mine.reward["pursuer"], theirs.reward_p)
        assert torch.equal(mine.reward["evader"], -theirs.reward_p)
        assert torch.equal(mine.applied["pursuer"], theirs.u_p_applied)  # clipped to 0.5
        assert torch.equal(mine.terminated, theirs.terminated) and torch.equal(mine.truncated, theirs.truncated)
        state, rules_state = mine.state, theirs.state


def test_every_start_is_a_pure_function_of_the_learners_key_and_episode_and_the_batch_does_not_matter():
    game = _two_cars()
    keys = rng.learner_keys(0, 4)
    batch = _play(game, keys, 30)
    alone = _play(game, keys[2:3], 30)
    for many, one in zip(batch, alone, strict=True):
        assert torch.equal(many[2:3], one)
    assert all(torch.equal(a, b) for a, b in zip(batch, _play(game, keys, 30), strict=True))  # deterministic
    state = game.reset(keys, torch.full((4,), 7, dtype=torch.int64))
    assert all(field.shape[0] == 4 for field in state) and state.x_e.dtype == F64 and state.steps.dtype == torch.int64


def test_the_two_car_spaces_name_the_observations_and_bound_the_steering():
    game = _two_cars(distance_input=("evader",))
    space = game.observation_space("pursuer")
    assert space.names == ("delta", "delta_dot", "D", "psi")
    assert space.ranges() == ((-1.0, 1.0), (-2.0, 2.0), (0.0, 2 * game.turn_distance), (-math.pi, math.pi))
    assert game.action_space("evader") == Box(("steer",), (-1.0,), (1.0,))
    assert game.agent_inputs("pursuer") == ("delta", "delta_dot") and game.agent_inputs("evader")[-1] == "D"
    assert game.max_steps == 600 and game.time_step == 0.1  # the rules' parameters read through
    with pytest.raises(ValueError, match="role must be one of"):
        game.observation_space("referee")


def test_inputs_from_the_two_car_space_are_the_papers_sets_exactly():
    game = _two_cars(distance_input=("evader",))
    cfg = QLFISConfig()
    inputs = configured_inputs(cfg, game.observation_space("evader"), game.agent_inputs("evader"),
                               game.mirrored("evader"))
    centers, sigmas, names = state_sets(cfg, game.distance_range)
    assert inputs.names == tuple(names) and inputs.index == (0, 1, 2) and inputs.mirrored == (True, True, False)
    assert torch.equal(inputs.centers, torch.stack(centers)) and torch.equal(inputs.sigmas, torch.stack(sigmas))
    assert inputs.sigmas[:, 0].tolist() == [0.75, 1.5, 0.75 * game.distance_range / 2]


def test_inputs_follow_the_space_the_methods_ranges_and_pick_observations_by_name():
    space = Box(("cos", "sin", "rate"), (-1.0, -1.0, -8.0), (1.0, 1.0, 8.0))
    inputs = fuzzy_inputs(space, ("rate", "sin"), n_mfs=5, overlap=0.5, ranges={"rate": (-4.0, 4.0)})
    assert inputs.index == (2, 1) and inputs.centers[0].tolist() == [-4.0, -2.0, 0.0, 2.0, 4.0]
    assert inputs.sigmas[0, 0].item() == 1.0 and inputs.sigmas[1, 0].item() == 0.25
    obs = torch.arange(12.0).view(4, 3)
    assert torch.equal(inputs(obs), obs[:, [2, 1]])
    assert even_sets(0.0, 1.0, 3, 0.75)[1].tolist() == [0.375] * 3
    with pytest.raises(ValueError, match=r"observations of \['cos', 'sin', 'rate'\], got \['speed'\]"):
        fuzzy_inputs(space, ("speed",))
    with pytest.raises(ValueError, match=r"method\.ranges\.rate must be"):
        fuzzy_inputs(space, ranges={"rate": (1.0, -1.0)})
    with pytest.raises(ValueError, match="infinite bounds"):
        fuzzy_inputs(Box(("v",), (-math.inf,), (math.inf,)))


def test_a_fuzzy_agent_built_on_a_space_sees_only_its_inputs():
    space = Box(("a", "b", "c"), (-1.0, -2.0, -3.0), (1.0, 2.0, 3.0))
    inputs = fuzzy_inputs(space, ("c", "a"))
    agent = FACLAgent(FACLConfig(), learners=2, keys=rng.learner_keys(0, 2), max_steer=2.0, episodes=10,
                      inputs=inputs)
    assert agent.actor.input_names == ["c", "a"] and agent.actor.in_features == 2
    state = agent.state()
    obs = torch.tensor([[0.5, 9.0, -1.0], [0.1, -9.0, 2.0]], dtype=F64)
    changed = obs.clone()
    changed[:, 1] = 0.0  # "b" is not an input: the action does not depend on it
    assert torch.equal(agent.greedy(state, obs), agent.greedy(state, changed))
    with pytest.raises(ValueError, match=r"method\.symmetry=actor needs a game with a mirror symmetry"):
        from fuzzytorch.agents import QLFISAgent

        QLFISAgent(QLFISConfig(symmetry="actor"), 2, rng.learner_keys(0, 2), 1.0, 10, inputs=inputs)


def test_any_gymnasium_env_is_a_game_whose_first_observations_are_the_seeded_resets():
    game = GymnasiumVectorGame("Pendulum-v1", learners=2, seed=7)
    state = game.reset(rng.learner_keys(0, 2), torch.ones(2, dtype=torch.int64))
    for k in range(2):
        expected, _ = gymnasium.make("Pendulum-v1").reset(seed=7 + k)
        np.testing.assert_array_equal(state.obs[k].numpy(), expected.astype(float))
    assert game.observation_space().names == ("obs_0", "obs_1", "obs_2") and game.max_steps == 200
    result = game.step(state, {"agent": torch.tensor([5.0, -0.5], dtype=F64)})
    assert result.applied["agent"].tolist() == [2.0, -0.5] and result.reward["agent"].dtype == F64
    assert isinstance(GymnasiumVectorGame("CartPole-v1", 1, 0).action_space(), Discrete)


def test_gymnasium_scores_a_controller_in_its_own_env_from_the_seeds_10000_plus_i():
    def push(obs: torch.Tensor) -> torch.Tensor:  # a fixed policy, (L, E, 3) -> (L, E)
        return obs[..., 2] * 0.3

    returns = gymnasium_returns("Pendulum-v1", push, learners=2, episodes=3, max_steps=20)
    assert returns.shape == (2, 3) and np.array_equal(returns[0], returns[1])
    for i in range(3):
        env = gymnasium.make("Pendulum-v1", max_episode_steps=20)
        obs, _ = env.reset(seed=10_000 + i)
        total, done = 0.0, False
        while not done:
            action = np.clip([obs[2] * 0.3], -2.0, 2.0).astype(np.float32)
            obs, reward, terminated, truncated, _ = env.step(action)
            total, done = total + float(reward), terminated or truncated
        assert returns[0, i] == pytest.approx(total, rel=1e-6)


@pytest.mark.parametrize("module", [fuzzytorch.games.two_cars, fuzzytorch.agents.inputs])
def test_the_docstring_examples_run(module):
    failures, tried = doctest.testmod(module, extraglobs={"torch": torch})
    assert tried > 0 and failures == 0


def test_the_two_car_game_passes_the_protocol_checker():
    from fuzzytorch.games.checks import check_game

    check_game(_two_cars(2, distance_input=("evader",)))
