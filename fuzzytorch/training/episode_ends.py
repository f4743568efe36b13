"""Episode starts inside the engine: a learner's restart is compiled into the chunk, never computed by the trainer.

:class:`EndingTick` wraps the :class:`~fuzzytorch.training.tick.Tick` for the engine, which plays it on an
:class:`EndState` (the tick's state and the per-learner episode bookkeeping).  At the start of every engine call,
inside the same compiled graph, before the loop of ticks, :meth:`EndingTick.begin` restarts the learners whose
restart is *pending*: ``select(pending, game.reset(keys, episode), game_state)``, each learning agent's
``begin_episode`` (the game's and the agents' own equations, nowhere copied), the episode's return and |TD| sum
zeroed, and the agent's state copied into ``last_good`` (what a learner that diverges later in the episode gets
back).  The loop then plays the plain tick.

The trainer marks a restart pending where an episode ended (after its records, its finite check, its evaluation
snapshot) and where a paused run resumes, so that every restart of a run goes through the same compiled code: a
paused, resumed or grown run plays its straight run bit for bit, and learner ``k`` of a batch its single run.
Eagerly (``train.compile=false``), the same function runs on :attr:`EndingTick.lanes` lanes
(:func:`~fuzzytorch.training.engine.on_lanes`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

import torch
from torch import Tensor

from fuzzytorch.agents.base import Agent, State
from fuzzytorch.games.protocol import Game, select
from fuzzytorch.training.engine import on_lanes
from fuzzytorch.training.tick import Tick, TickState


class EndState(NamedTuple):
    """What the engine plays from and writes into: the tick's state and every learner's episode bookkeeping."""

    tick: TickState
    keys: Tensor  # (L,) int64: the learners' keys (a game's reset draws its start from them)
    episode: Tensor  # (L,) int64: the episode being played (1-based)
    pending: Tensor  # (L,) bool: restart at the start of the next engine call
    last_good: dict[str, State]  # learning role -> the agent's state at its last episode start


def _where(mask: Tensor, new: Tensor, old: Tensor) -> Tensor:
    return torch.where(mask.view(-1, *([1] * (old.dim() - 1))), new, old)


@dataclass(frozen=True)
class EndingTick:
    """The tick of ``tick`` with the restarts of the learning ``roles`` at each engine call's start.

    Args:
        tick: the pure tick (what the engine's loop plays, on ``state.tick``).
        learning: the roles that learn (their agents begin episodes; their states are kept as ``last_good``).
        lanes: the learner lanes an eager :meth:`begin` runs on (the compiled chunks' padding, so that eager kernels
            too compute a learner's start whatever its batch; 0: as given).
    """

    tick: Tick
    learning: tuple[str, ...]
    lanes: int = 0

    @property
    def game(self) -> Game:
        return self.tick.game

    @property
    def agents(self) -> Mapping[str, Agent]:
        return self.tick.agents

    @staticmethod
    def part(s: EndState) -> TickState:
        """What the loop of ticks carries."""
        return s.tick

    @staticmethod
    def joined(s: EndState, part: TickState) -> EndState:
        return s._replace(tick=part)

    def begin(self, s: EndState, running: Tensor) -> EndState:
        """The pending restarts of the ``running`` learners (bool ``(L,)``): new games and new episodes
        ``s.episode``, on :attr:`lanes` lanes when more than ``L``."""
        L, mask = running.shape[0], s.pending & running
        # eagerly, nothing to restart calls no reset (a Gymnasium env's resets every env; traced code never branches)
        if not torch.compiler.is_compiling() and type(mask) is Tensor and not bool(mask.any()):
            return s
        return on_lanes(max(self.lanes, L), L, self._begin, s, running)

    def _begin(self, s: EndState, running: Tensor) -> EndState:
        mask, t = s.pending & running, s.tick
        game = select(mask, self.game.reset(s.keys, s.episode), t.game)
        agents, last_good = dict(t.agents), dict(s.last_good)
        for role in self.learning:
            state = self.agents[role].begin_episode(t.agents[role], mask, s.episode)
            agents[role] = state
            last_good[role] = {k: _where(mask, state[k], v) for k, v in s.last_good[role].items()}
        zero = torch.zeros_like(t.episode_return)
        tick = TickState(game, agents, t.steps, torch.where(mask, zero, t.episode_return),
                         torch.where(mask, zero, t.episode_td))
        return s._replace(tick=tick, pending=s.pending & ~mask, last_good=last_good)

    def __call__(self, s: TickState, active: Tensor):
        return self.tick(s, active)
