"""One tick of every learner's game and agents, as a pure function: what the engine loops, eagerly or compiled.

::

    obs -> each role's agent.act -> game.step -> reward, next obs, done -> each role's agent.learn -> TD errors

It knows the game and agent protocols only (:mod:`fuzzytorch.games.protocol`, :mod:`fuzzytorch.agents.base`): any
game with any number of roles, each played by an agent (a learner, or a strategy that never learns).

Learners that are not ``active`` (finished, frozen, paused, or whose episode ended earlier in a chunk) sit still:
their game, counters and agent states do not move.  Everything random is keyed by each learner's own counters
(:mod:`fuzzytorch.rng`), so a learner's trajectory does not depend on which other learners share the batch.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import torch
from torch import Tensor

from fuzzytorch.agents.base import Agent, State, Transition
from fuzzytorch.games.protocol import Game, select


class TickState(NamedTuple):
    """Everything a tick reads and writes, every tensor with the learner dim first: the one object that passes
    between the trainer and the engine."""

    game: Any  # the game's state (a NamedTuple of (L, …) tensors)
    agents: dict[str, State]  # role -> the agent's state (empty for a role played by a strategy)
    steps: Tensor  # (L,) int64: ticks each learner has played, the counter of its exploration noise
    episode_return: Tensor  # (L,) the return of the episode so far
    episode_td: Tensor  # (L,) the sum of |TD error| over the episode so far


class TickResult(NamedTuple):
    """A tick's (or a chunk's) new state and bool ``(L,)`` masks: episodes that ended, ended by termination (a
    capture, a pole that fell, a goal reached), and learners whose TD error became non-finite (reported, never
    applied)."""

    state: TickState
    ended: Tensor
    captured: Tensor
    bad: Tensor


@dataclass(frozen=True)
class Tick:
    """The pure tick of ``game`` (any :class:`~fuzzytorch.games.protocol.Game`) played by ``agents``, one per role.

    Args:
        game: the game.
        agents: ``{role: agent}`` for every role of the game; their ``act``/``learn`` are called with the states in
            :class:`TickState`.
        return_sign: the logged return is ``return_sign ×`` the reward of ``return_role``.
        return_role: the role whose reward is logged (default: the game's first role).
    """

    game: Game
    agents: Mapping[str, Agent]
    return_sign: float = 1.0
    return_role: str | None = None

    def __call__(self, s: TickState, active: Tensor) -> TickResult:
        """Plays one tick for the learners in ``active`` (bool ``(L,)``)."""
        game, roles = self.game, self.game.roles
        obs = game.observe(s.game)
        actions = {role: self.agents[role].act(s.agents[role], obs[role], s.steps) for role in roles}
        result = game.step(s.game, actions)
        next_obs = game.observe(result.state)
        term, trunc = result.terminated, result.truncated
        agents: dict[str, State] = {}
        td = torch.zeros_like(s.episode_return)
        for role in roles:
            transition = Transition(obs[role], actions[role], result.applied[role], result.reward[role], next_obs[role],
                                    term, trunc, active)
            agents[role], td_error = self.agents[role].learn(s.agents[role], transition)
            td = td + td_error.abs()
        zero = torch.zeros_like(s.episode_return)
        reward = result.reward[self.return_role or roles[0]].to(zero.dtype)
        state = TickState(
            game=select(active, result.state, s.game),
            agents=agents,
            steps=s.steps + active.to(s.steps.dtype),
            episode_return=s.episode_return + torch.where(active, reward * self.return_sign, zero),
            episode_td=s.episode_td + torch.where(active, td, zero),
        )
        ended = active & (term | trunc)
        return TickResult(state, ended, ended & term, active & ~torch.isfinite(td))
