"""One tick of every learner's game and agents, as a pure function: what the engine loops, eagerly or compiled.

::

    obs -> each role's agent.act -> game.step -> reward, next obs, done -> each role's agent.learn -> TD errors

It knows the game and agent protocols only (:mod:`fuzzytorch.games.protocol`, :mod:`fuzzytorch.agents.base`): any
game with any number of roles, each played by an agent (a learner, or a strategy that never learns).

Roles of a game's :attr:`~fuzzytorch.games.protocol.Game.role_groups` played by agents of one method with the same
settings are **stacked**: one call of ``act`` and one of ``learn`` serve the whole group, on the roles' states,
observations and transitions concatenated along the learner dim (``n · L`` lanes, lane ``i · L + k`` learner ``k`` of
the group's ``i``-th role; :meth:`~fuzzytorch.agents.base.Agent.stacked`), and the results are split back per role.
Each role keeps its own state (its own actor and critic) and its own random stream; the traced tick holds one
agent's graph for the group instead of one per role.

Learners that are not ``active`` (finished, frozen, paused, or whose episode ended earlier in a chunk) sit still:
their game, counters and agent states do not move.  Everything random is keyed by each learner's own counters
(:mod:`fuzzytorch.rng`), so a learner's trajectory does not depend on which other learners share the batch.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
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
        stack: stack the roles of each of the game's ``role_groups`` whose agents can share a call (default);
            False plays every role by its own agent (the same numbers to float rounding, a graph per role).

    Attributes:
        units: ``(roles, agent)`` pairs, one call of ``act`` and ``learn`` each: a stacked group's shell, or one
            role's own agent.
    """

    game: Game
    agents: Mapping[str, Agent]
    return_sign: float = 1.0
    return_role: str | None = None
    stack: bool = True
    units: tuple[tuple[tuple[str, ...], Agent], ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        groups, roles = tuple(getattr(self.game, "role_groups", ())), self.game.roles
        named = [role for group in groups for role in group]
        if len(set(named)) != len(named) or not set(named) <= set(roles):
            raise ValueError(f"role_groups must name roles of the game {list(roles)}, each in one group at most; "
                             f"got {[list(group) for group in groups]}")
        units, stacked = [], set()
        for group in groups if self.stack else ():
            members = [self.agents[role] for role in group]
            shell = members[0].stacked(members) if len(group) > 1 else None
            if shell is not None:
                units.append((tuple(group), shell))
                stacked.update(group)
        units += [((role,), self.agents[role]) for role in self.game.roles if role not in stacked]
        object.__setattr__(self, "units", tuple(units))

    def __call__(self, s: TickState, active: Tensor) -> TickResult:
        """Plays one tick for the learners in ``active`` (bool ``(L,)``)."""
        game, roles = self.game, self.game.roles
        obs = game.observe(s.game)
        actions: dict[str, Tensor] = {}
        for group, agent in self.units:
            n = len(group)
            actions.update(_split(agent.act(_joined(s.agents, group), _cat(obs, group), _repeat(s.steps, n)), group))
        result = game.step(s.game, actions)
        next_obs = game.observe(result.state)
        term, trunc = result.terminated, result.truncated
        agents: dict[str, State] = {}
        td_errors: dict[str, Tensor] = {}
        for group, agent in self.units:
            n = len(group)
            transition = Transition(_cat(obs, group), _cat(actions, group), _cat(result.applied, group),
                                    _cat(result.reward, group), _cat(next_obs, group), _repeat(term, n),
                                    _repeat(trunc, n), _repeat(active, n))
            state, td_error = agent.learn(_joined(s.agents, group), transition)
            agents.update(_split(state, group))
            td_errors.update(_split(td_error, group))
        agents = {role: agents[role] for role in roles}  # the game's order, whatever the units' (the packed layout)
        td = torch.zeros_like(s.episode_return)
        for role in roles:  # (in the roles' order, stacked or not)
            td = td + td_errors[role].abs()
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


def _cat(values: Mapping[str, Tensor], group: tuple[str, ...]) -> Tensor:
    """The group's tensors concatenated along the learner dim (one role's as it is)."""
    return values[group[0]] if len(group) == 1 else _lanes([values[role] for role in group])


def _lanes(tensors: list[Tensor]) -> Tensor:
    """``torch.cat(tensors)`` along the learner dim, laid out with the lanes innermost in memory (a view of a
    ``(…, n · L)`` tensor), as the engine packs every leaf: compiled, the agent's loops over a stacked ``(n · L, R)``
    tensor then vectorise over the lanes rather than over its ``R`` rules."""
    if tensors[0].dim() == 1:
        return torch.cat(tensors)
    return torch.cat([t.movedim(0, -1) for t in tensors], -1).movedim(-1, 0)


def _repeat(x: Tensor, n: int) -> Tensor:
    """A per-learner ``(L,)`` tensor for each of ``n`` stacked roles."""
    return x if n == 1 else x.repeat(n)


def _joined(states: Mapping[str, State], group: tuple[str, ...]) -> State:
    """The group's agent states, entry by entry concatenated along the learner dim."""
    if len(group) == 1:
        return states[group[0]]
    return {name: _lanes([states[role][name] for role in group]) for name in states[group[0]]}


def _split(value: Any, group: tuple[str, ...]) -> dict[str, Any]:
    """``{role: its lanes}`` of a stacked result (a tensor, or a state of tensors), the inverse of :func:`_cat`."""
    if len(group) == 1:
        return {group[0]: value}
    n = len(group)
    if isinstance(value, Tensor):
        return dict(zip(group, value.chunk(n), strict=True))
    parts = {name: tensor.chunk(n) for name, tensor in value.items()}
    return {role: {name: chunks[i] for name, chunks in parts.items()} for i, role in enumerate(group)}
