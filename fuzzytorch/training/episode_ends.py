"""Episode ends inside the engine: the tick with restarts, records and the finite check, as one pure function.

:class:`EndingTick` wraps the :class:`~fuzzytorch.training.tick.Tick`: the engine loops it, compiled or eagerly, on
an :class:`EndState` (the tick's state and the per-learner episode bookkeeping).  A learner whose episode ends goes
on at once inside the same call when nothing outside needs to see it:

- **restart**: ``select(mask, game.reset(keys, episode), game_state)`` and each learning agent's
  ``begin_episode`` (the game's and the agents' own equations, nowhere copied), the episode's return and |TD| sum
  zeroed, and the agent's state copied into ``last_good`` (what a learner that diverges later in the episode gets
  back).  A restart is *pending* from the episode end until the next tick the learner plays, so a learner whose
  restart falls between two calls, or after a pause (Python sets ``pending`` on resume), restarts through the same
  code: a paused, resumed or grown run plays its straight run bit for bit.
- **records**: the ended episode's number, length, capture flag, return, Σ|TD| and the agents'
  ``episode_statistics`` go into a ring of :data:`RING` rows per learner, which the trainer drains into its
  ``(L, E)`` tables after each call.
- **the finite check**: every floating entry of each learning agent's state must be finite at the end.

A learner *stops* at an episode end instead (the engine's ``ended`` flag, handled by the trainer in Python, as
before) where Python must act: its state is not finite, it ended episode ``limit`` (the budget, ``train.stop_after``,
an evaluation snapshot, a watched learner's every episode, a requested stop; the trainer sets ``limit`` before each
call), or its ring is full.  Which of the two happens changes when a learner restarts, never what it computes: every
value is a function of the learner's own state and counters.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
import torch
from torch import Tensor
from torch.utils._pytree import tree_map

from fuzzytorch.agents.base import Agent, State
from fuzzytorch.games.protocol import Game, select
from fuzzytorch.training.engine import on_lanes
from fuzzytorch.training.tick import Tick, TickResult, TickState

WIDTH = 16  # learners that restart in one tick at most (one vector block, engine.LANES; the others wait a tick)
RING = 16  # episode ends a learner records inside one engine call before it stops for the trainer to drain them
FIELDS = ("episode", "length", "captured", "return", "td")  # a ring row's first columns; the agents' statistics follow


class EndState(NamedTuple):
    """What :class:`EndingTick` reads and writes: the tick's state and every learner's episode bookkeeping."""

    tick: TickState
    keys: Tensor  # (L,) int64: the learners' keys (a game's reset draws its start from them)
    episode: Tensor  # (L,) int64: the episode being played (1-based)
    limit: Tensor  # (L,) int64: the last episode a learner may end and go on after without the trainer
    pending: Tensor  # (L,) bool: restart before the next tick
    count: Tensor  # (L,) int64: rows of the ring filled since the last drain
    ring: Tensor  # (L, RING, len(FIELDS) + statistics) float64: the episode ends recorded inside the engine
    last_good: dict[str, State]  # learning role -> the agent's state at its last episode start


def _where(mask: Tensor, new: Tensor, old: Tensor) -> Tensor:
    return torch.where(mask.view(-1, *([1] * (old.dim() - 1))), new, old)


@dataclass(frozen=True)
class EndingTick:
    """The tick of ``tick`` with the episode ends of the learning ``roles`` inside; see the module docstring.

    Args:
        tick: the pure tick.
        learning: the roles that learn (their agents begin episodes and are checked for finite states).
        statistics: ``(role, name)`` of every agent statistic recorded, in ring column order (:func:`statistics`).
        lanes: the learner lanes an eager restart runs on (:func:`~fuzzytorch.training.engine.on_lanes`: the
            compiled chunks' padding, so that eager kernels too compute a learner's start whatever its batch).
    """

    tick: Tick
    learning: tuple[str, ...]
    statistics: tuple[tuple[str, str], ...]
    lanes: int = 0
    starts: tuple[Tensor, object] | None = None  # (first episode, its games): :meth:`prepare`'s

    @property
    def game(self) -> Game:
        return self.tick.game

    @property
    def agents(self) -> Mapping[str, Agent]:
        return self.tick.agents

    def prepare(self, s: EndState) -> EndingTick:
        """This tick with the games every learner may start within one engine call made ahead: the game's
        ``reset`` of episodes ``s.episode + j``, ``j = 0 … RING`` (a learner restarts at most ``RING + 1`` times in
        a call: its pending restart, then one per ring row), as one ``(L, RING + 1)`` batch, computed before the
        compiled loop (whose body cannot hold the tensor literals a reset may create) and read by :meth:`restart`.
        Eagerly, on :attr:`lanes` lanes (:func:`~fuzzytorch.training.engine.on_lanes`)."""
        L = s.episode.shape[0]
        episodes = s.episode.unsqueeze(1) + torch.arange(RING + 1, device=s.episode.device)
        keys = s.keys.unsqueeze(1).expand(episodes.shape)
        games = on_lanes(max(self.lanes, L), L, self.game.reset, keys, episodes)
        return replace(self, starts=(s.episode.clone(), games))

    def restart(self, s: EndState, mask: Tensor) -> tuple[EndState, Tensor]:
        """New games and new episodes ``s.episode`` for the learners in ``mask`` (bool ``(L,)``), at most
        :data:`WIDTH` of them (the first ones; the others stay pending); the games are :meth:`prepare`'s.

        A learner whose agent state is not finite (the check at an episode end, before the next start) does not
        restart: it is returned in the bool ``(L,)`` mask, its episode counter back at the episode that ended."""
        return self._restart(s, mask, *self.starts)

    def _restart(self, s: EndState, mask: Tensor, first: Tensor, games: object) -> tuple[EndState, Tensor]:
        # the WIDTH first learners of mask, gathered: one full vector block whatever the batch, with work
        # proportional to the restarts, not to the learners; unused places repeat the first one (the same inputs
        # give the same values, so its repeated writes agree)
        idx = torch.nonzero_static(mask, size=WIDTH, fill_value=-1).view(-1)
        idx = torch.where(idx < 0, idx[0].clamp(min=0), idx)
        t, want = s.tick, mask[idx]
        agents = {role: {k: v[idx] for k, v in t.agents[role].items()} for role in self.learning}
        finite = torch.ones_like(want)
        for role in self.learning:
            for nonfinite in self.agents[role].nonfinite(agents[role]).values():
                finite = finite & ~nonfinite
        go, episode = want & finite, s.episode[idx]
        row = (episode - first[idx]).clamp(0, RING)
        game = select(go, tree_map(lambda x: x[idx, row], games), tree_map(lambda x: x[idx], t.game))
        zero = torch.zeros_like(t.episode_return[idx])
        out_agents, last_good = dict(t.agents), dict(s.last_good)
        for role in self.learning:
            state = self.agents[role].begin_episode(agents[role], go, episode)
            out_agents[role] = {k: v.index_put((idx,), state[k]) for k, v in t.agents[role].items()}
            last_good[role] = {k: v.index_put((idx,), _where(go, state[k], v[idx])) for k, v in last_good[role].items()}
        tick = TickState(tree_map(lambda x, new: x.index_put((idx,), new), t.game, game), out_agents, t.steps,
                         t.episode_return.index_put((idx,), torch.where(go, zero, t.episode_return[idx])),
                         t.episode_td.index_put((idx,), torch.where(go, zero, t.episode_td[idx])))
        bad = torch.zeros_like(mask).index_put((idx,), want & ~finite)
        started = torch.zeros_like(mask).index_put((idx,), go)
        return s._replace(tick=tick, episode=s.episode - bad.to(s.episode.dtype), pending=s.pending & ~started & ~bad,
                          last_good=last_good), bad

    def __call__(self, s: EndState, active: Tensor) -> TickResult:
        """The pending restarts of the ``active`` learners, one tick, and the episode ends (what the compiled engine
        loops: no branch on a tensor's value)."""
        s, bad = self.restart(s, s.pending & active)
        return self._ends(s, active, bad)

    def eager(self, s: EndState, active: Tensor) -> TickResult:
        """The same for the eager engine, which skips the restart when no learner has one pending."""
        restart = s.pending & active
        bad = torch.zeros_like(restart)
        if bool(restart.any()):
            s, bad = self.padded_restart(s, restart)
        return self._ends(s, active, bad)

    def padded_restart(self, s: EndState, mask: Tensor) -> tuple[EndState, Tensor]:
        """:meth:`restart` on :attr:`lanes` learner lanes (eager kernels, whatever the batch)."""
        L = mask.shape[0]
        return on_lanes(max(self.lanes, L, WIDTH), L, self._restart, s, mask, *self.starts)

    def _ends(self, s: EndState, active: Tensor, bad: Tensor) -> TickResult:
        # (a learner whose restart waits, or that failed its finite check, sits still)
        result = self.tick(s.tick, active & ~s.pending & ~bad)
        t = result.state
        ended = result.ended & ~result.bad
        go_on = ended & (s.episode < s.limit) & (s.count < RING)
        values = [s.episode, t.game.steps, result.captured, t.episode_return, t.episode_td]
        values += [self.agents[role].episode_statistics(t.agents[role])[name] for role, name in self.statistics]
        row = torch.stack([v.to(s.ring.dtype) for v in values], dim=1)
        lanes = torch.arange(ended.shape[0], device=ended.device)
        slot = s.count.clamp(max=RING - 1)
        ring = s.ring.index_put((lanes, slot), _where(go_on, row, s.ring[lanes, slot]))
        step = go_on.to(s.count.dtype)
        s = s._replace(tick=t, episode=s.episode + step, pending=s.pending | go_on, count=s.count + step, ring=ring)
        return TickResult(s, result.ended & ~go_on, result.captured & ~go_on, result.bad | bad)


def statistics(agents: Mapping[str, Agent], learning: tuple[str, ...]) -> tuple[tuple[str, str], ...]:
    """``(role, name)`` of every per-episode statistic the learning agents track (``episode_statistics``)."""
    return tuple((role, name) for role in learning for name in agents[role].episode_statistics(agents[role].state()))


def empty_ring(learners: int, statistics_: int, device: torch.device) -> Tensor:
    return torch.zeros(learners, RING, len(FIELDS) + statistics_, dtype=torch.float64, device=device)


# ---------------------------------------------------------------------------------------------- the trainer's side
def limits(trainer) -> Tensor:
    """The last episode each learner of ``trainer`` may end and go on after inside the engine: the budget,
    ``train.stop_after``, the next evaluation snapshot (``eval.every``); the current one for a watched learner
    (``log.learners``) or after a requested stop."""
    if trainer.stop_requested:
        return trainer.episode.clone()
    limit = torch.full_like(trainer.episode, trainer.E)
    if trainer.cfg.train.stop_after is not None:
        limit.clamp_(max=trainer.cfg.train.stop_after)
    every = trainer.cfg.eval.every
    if every > 0 and trainer.learning:
        limit = torch.minimum(limit, (trainer.episode + every - 1) // every * every)
    watched = [k for k in trainer.watched if k < trainer.L]
    limit[watched] = trainer.episode[watched]
    return limit


def unchecked_starts(trainer) -> Tensor:
    """The learners of ``trainer`` whose episode ended inside the last engine call too late for the call to check
    their state at the restart, and whose state is not finite: their restart cancelled, their episode counter back
    at the episode that ended (as a check inside the call leaves them), for the trainer to freeze."""
    bad = torch.zeros_like(trainer.restarting)
    if not bool(trainer.restarting.any()):
        return bad
    for role in trainer.learning:
        for mask in trainer.agents[role].nonfinite().values():
            bad |= trainer.restarting & mask
    trainer.episode -= bad.to(trainer.episode.dtype)
    trainer.restarting &= ~bad
    return bad


def drain(trainer) -> None:
    """The episode ends the engine recorded in ``trainer``'s ring, into its ``(L, E)`` tables; the ring emptied."""
    counts = trainer.count.cpu().numpy()
    if not counts.any():
        return
    learners, slots = np.nonzero(np.arange(RING)[None, :] < counts[:, None])
    rows = trainer.ring.cpu().numpy()[learners, slots]
    length = rows[:, 1].astype(np.int64)
    first = len(FIELDS)
    record(trainer, learners, rows[:, 0].astype(np.int64) - 1, length, rows[:, 2] != 0, rows[:, 3], rows[:, 4],
           {key: rows[:, first + i] for i, key in enumerate(trainer.statistics)})
    trainer.count.zero_()


def record(trainer, learners: np.ndarray, cols: np.ndarray, length: np.ndarray, captured: np.ndarray,
           returns: np.ndarray, td: np.ndarray, stats: dict[tuple[str, str], np.ndarray]) -> None:
    """Episodes ``cols`` (0-based) of ``learners`` into ``trainer``'s ``(L, E)`` tables: lengths, capture steps,
    returns, mean |TD| and the agents' statistics (``(role, name) ->`` per-episode sums), each per tick."""
    ticks = np.maximum(length, 1)
    trainer.lengths[learners, cols] = length
    trainer.capture_step[learners, cols] = np.where(captured, length, -1)
    trainer.returns[learners, cols] = returns
    trainer.td_abs[learners, cols] = td / ticks
    for (role, name), value in stats.items():
        table = trainer.agent_stats[role].setdefault(name, np.full((trainer.L, trainer.E), np.nan))
        table[learners, cols] = value / ticks


def record_watched(trainer, idx: Tensor, learners: np.ndarray, cols: np.ndarray) -> None:
    """The controllers of the watched learners (``log.learners``; they stop at every end) that just ended an
    episode: learners ``idx`` (a tensor; ``learners`` as numbers), episodes ``cols`` (0-based)."""
    watched = [(i, trainer.watched.index(k)) for i, k in enumerate(learners.tolist()) if k in trainer.watched]
    if not watched:
        return
    for role in trainer.learning:
        for name, value in trainer.agents[role].controller().items():
            table = trainer.watched_controllers[role].setdefault(
                name, np.full((len(trainer.watched), trainer.E, *value.shape[1:]), np.nan))
            for i, w in watched:
                table[w, cols[i]] = value[idx[i]].cpu().numpy()
