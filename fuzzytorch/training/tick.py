"""One tick of every learner's game and agents, as a pure function: what the engine loops, eagerly or compiled.

::

    obs -> each role's agent.act -> game.step -> reward, next obs, done -> each role's agent.learn -> TD errors

Learners that are not ``active`` (finished, frozen, paused, or whose episode ended earlier in a chunk) sit still:
their game, counters and agent states do not move.  Everything random is keyed by each learner's own counters
(:mod:`fuzzytorch.rng`), so a learner's trajectory does not depend on which other learners share the batch.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

import torch
from torch import Tensor

from fuzzytorch.agents.base import Agent, State, Transition
from fuzzytorch.games import GameState, PursuitEvasion, select_state

ROLES = ("pursuer", "evader")


class TickState(NamedTuple):
    """Everything a tick reads and writes, every tensor with the learner dim first: the one object that passes
    between the trainer and the engine."""

    game: GameState
    agents: dict[str, State]  # role -> the agent's state (empty for a classical player)
    steps: Tensor  # (L,) int64: ticks each learner has played, the counter of its exploration noise
    episode_return: Tensor  # (L,) the return of the episode so far
    episode_td: Tensor  # (L,) the sum of |TD error| over the episode so far


class TickResult(NamedTuple):
    """A tick's (or a chunk's) new state and bool ``(L,)`` masks: episodes that ended, ended by capture, and
    learners whose TD error became non-finite (reported, never applied)."""

    state: TickState
    ended: Tensor
    captured: Tensor
    bad: Tensor


@dataclass(frozen=True)
class Tick:
    """The pure tick of ``game`` played by ``agents`` (``{"pursuer": …, "evader": …}``).

    Args:
        game: the game's rules.
        agents: one agent per role; their ``act``/``learn`` are called with the states in :class:`TickState`.
        return_sign: the logged return is ``return_sign ×`` the pursuer's reward (−1 when only the evader learns).
    """

    game: PursuitEvasion
    agents: Mapping[str, Agent]
    return_sign: float = 1.0

    def __call__(self, s: TickState, active: Tensor) -> TickResult:
        """Plays one tick for the learners in ``active`` (bool ``(L,)``)."""
        game = self.game
        obs = game.observe_both(s.game)
        actions = [self.agents[role].act(s.agents[role], obs[i], s.steps) for i, role in enumerate(ROLES)]
        result = game.step(s.game, *actions)
        next_obs = game.observe_both(result.state)
        term, trunc = result.terminated, result.truncated
        applied = (result.u_p_applied, result.u_e_applied)
        rewards = (result.reward_p, -result.reward_p)
        agents: dict[str, State] = {}
        td = torch.zeros_like(s.episode_return)
        for i, role in enumerate(ROLES):
            transition = Transition(obs[i], actions[i], applied[i], rewards[i], next_obs[i], term, trunc, active)
            agents[role], td_error = self.agents[role].learn(s.agents[role], transition)
            td = td + td_error.abs()
        zero = torch.zeros_like(s.episode_return)
        state = TickState(
            game=select_state(active, result.state, s.game),
            agents=agents,
            steps=s.steps + active.to(s.steps.dtype),
            episode_return=s.episode_return + torch.where(active, result.reward_p * self.return_sign, zero),
            episode_td=s.episode_td + torch.where(active, td, zero),
        )
        ended = active & (term | trunc)
        return TickResult(state, ended, ended & term, active & ~torch.isfinite(td))
