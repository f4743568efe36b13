"""Agents: one protocol (:class:`Agent`: pure ``act``/``learn``/``begin_episode``/``greedy`` over its state) for
every method and role, and the registry of methods.

The registry is the one table behind both the configuration (each method's schema, for Hydra's ``method=…``
group) and the learners the trainer builds: :func:`register_method` adds a method to both.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fuzzytorch.agents.base import Agent, State, Transition, output_and_gradients, prefixed, sub
from fuzzytorch.agents.classical import ClassicalAgent, ClassicalConfig
from fuzzytorch.agents.dai import DaiAgent, DaiConfig
from fuzzytorch.agents.facl import FACLAgent, FACLConfig
from fuzzytorch.agents.fql import FQLAgent, FQLConfig
from fuzzytorch.agents.qlearning import QLearningAgent, QLearningConfig
from fuzzytorch.agents.qlfis import QLFISAgent, QLFISConfig
from fuzzytorch.agents.rgfacl import RGFACLAgent, RGFACLConfig
from fuzzytorch.agents.sb3 import SB3_RUNNER, NetworkPolicyAgent, PPOConfig, SACConfig, check_sb3_run


@dataclass(frozen=True)
class Method:
    """A method: its configuration schema (a dataclass whose ``name`` field is the method's name, validated in
    ``__post_init__``), the agent it builds for a learning role (``None``: nothing learns) and, for a method that
    trains outside the engine (Stable-Baselines3), its ``runner(cfg, out_dir) -> results`` in place of
    :func:`fuzzytorch.training.run`'s trainer."""

    schema: type
    builder: Callable[..., Agent] | None
    runner: Callable[[Any, Path], dict] | str | None = None
    distance_input: bool = False  # its builder takes distance_range= (the role also sees the distance D)
    observation_inputs: bool = False  # its builder takes inputs= (FuzzyInputs from the game's observation space)
    check: Callable[[Any], object] | None = None  # check(cfg) on the whole configuration; raises ValueError
    discrete_action: bool = False  # its builder takes observation_space=, action_space= (a Discrete), no max_steer=


METHODS: dict[str, Method] = {}


def register_method(name: str, schema: type, builder: Callable[..., Agent] | None,
                    runner: Callable[[Any, Path], dict] | str | None = None, distance_input: bool = False,
                    observation_inputs: bool = False, check: Callable[[Any], object] | None = None,
                    discrete_action: bool = False) -> None:
    """Make ``method=name`` a method: ``builder(cfg, learners=, keys=, max_steer=, episodes=, dtype=, device=,
    stream=)`` builds its learner for one role (``cfg`` an instance of ``schema``); ``runner``, if given, trains
    and evaluates a whole run instead of the trainer (``run(cfg, out_dir)`` hands it the validated config);
    ``distance_input``: the builder also takes ``distance_range=`` (``game.distance_input``: the role's actor and
    critic see the distance ``D`` too); ``observation_inputs``: the builder also takes ``inputs=``
    (:class:`~fuzzytorch.agents.inputs.FuzzyInputs` built from the game's observation space: the method serves any
    game with a one-dimensional action in ``[-a, a]``, ``max_steer=a``); ``discrete_action``: the method serves a
    game with a discrete action space (:class:`~fuzzytorch.games.protocol.Discrete`) and only such a game, its
    builder taking the role's ``observation_space=`` and ``action_space=`` in place of ``max_steer=``;
    ``check(cfg)``, if given, refuses at composition (``ValueError``) a whole configuration the method cannot
    run."""
    METHODS[name] = Method(schema, builder, runner, distance_input, observation_inputs, check, discrete_action)


def make_agent(cfg, **kwargs) -> Agent:
    """The learning agent for a method config (see :func:`register_method`)."""
    method = METHODS.get(cfg.name)
    if method is None or method.builder is None:
        learning = sorted(k for k, m in METHODS.items() if m.builder is not None)
        raise ValueError(f"method.name must be one of {learning}, got {cfg.name!r}")
    return method.builder(cfg, **kwargs)


register_method("classical", ClassicalConfig, None)
register_method("qlfis", QLFISConfig, QLFISAgent, distance_input=True, observation_inputs=True)
# qlfis_robust: a preset of QLFIS's options (conf/method/qlfis_robust.yaml)
register_method("qlfis_robust", QLFISConfig, QLFISAgent, distance_input=True, observation_inputs=True)
register_method("qlearning", QLearningConfig, QLearningAgent)
register_method("dai", DaiConfig, DaiAgent)
register_method("facl", FACLConfig, FACLAgent, distance_input=True, observation_inputs=True)
register_method("rgfacl", RGFACLConfig, RGFACLAgent, distance_input=True, observation_inputs=True)
register_method("fql", FQLConfig, FQLAgent, discrete_action=True)
# SB3 trains outside the engine: its runner is training's, named here (imported only when a run needs it)
register_method("ppo", PPOConfig, NetworkPolicyAgent, runner=SB3_RUNNER, check=check_sb3_run)
register_method("sac", SACConfig, NetworkPolicyAgent, runner=SB3_RUNNER, check=check_sb3_run)

__all__ = ["METHODS", "Agent", "ClassicalAgent", "ClassicalConfig", "DaiAgent", "DaiConfig", "FACLAgent", "FACLConfig",
           "FQLAgent", "FQLConfig", "Method", "NetworkPolicyAgent", "PPOConfig", "QLFISAgent", "QLFISConfig",
           "QLearningAgent", "QLearningConfig", "RGFACLAgent", "RGFACLConfig", "SACConfig", "State", "Transition",
           "make_agent", "output_and_gradients", "prefixed", "register_method", "sub"]
