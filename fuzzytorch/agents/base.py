"""The protocol every method implements: an ``nn.Module`` whose ``act``/``learn`` are pure functions of its state.

One agent plays one role of a game (the pursuer or the evader, a pendulum's controller) for ``L`` independent
learners at once.  Its **state** is a flat
dict of tensors, each with the learner dim first, named as in ``state_dict()``: the parameters and persistent
buffers that carry the learner dim (eligibility traces, learning rates, random keys: everything that changes or
that the functions read per learner).  The module holds
the current state between calls; the functions never touch it::

    state = agent.state()                                  # references to the module's own tensors
    action = agent.act(state, obs, steps)                  # exploring action (L,)
    state, td_error = agent.learn(state, transition)       # new tensors; nothing is changed in place
    agent.load_state(state)                                # copied back into the module

and at an episode start ``state = agent.begin_episode(state, mask, episode)`` (schedules, trace resets).
Because they are pure, the training engine compiles the same functions into one loop of many ticks
(:mod:`fuzzytorch.training.engine`) and the eager loop runs them as they are: a method, or an agent a user writes
from :mod:`fuzzytorch.nn` and :func:`fuzzytorch.optim.td_lambda`, is fast without a second copy of its code.

Rules for ``act``, ``learn``, ``begin_episode`` and ``greedy``: read learner data only from ``state`` (constants,
hyper-parameters and non-persistent buffers may come from ``self``), change nothing in place, and branch on no
tensor value (use ``torch.where``), so that they trace into one graph.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import NamedTuple

import torch
from torch import Tensor, nn

Policy = Callable[[Tensor], Tensor]
State = dict[str, Tensor]


class Transition(NamedTuple):
    """One tick of experience for one role, every field ``(L, …)`` (see :mod:`fuzzytorch.games.protocol`)."""

    obs: Tensor  # (L, n_obs) observation at t (the two-car game: [δ, δ̇, D, ψ])
    action: Tensor  # (L,) the exploring action the agent chose
    applied: Tensor  # (L,) the action the game applied (clipped to its bounds)
    reward: Tensor  # (L,) r_{t+1} of this role (two-car: eq. (37) for the pursuer, its negative for the evader)
    next_obs: Tensor  # (L, n_obs)
    terminated: Tensor  # (L,) bool: the game ended (capture, a goal reached)
    truncated: Tensor  # (L,) bool: time limit
    active: Tensor  # (L,) bool: learners that may update (not frozen, finished or paused)


def sub(state: Mapping[str, Tensor], prefix: str) -> State:
    """The entries of ``state`` under ``prefix.``, with the prefix removed (``sub(s, "critic")`` gives the names a
    ``torch.func.functional_call`` of ``self.critic`` expects)."""
    start = prefix + "."
    return {k[len(start):]: v for k, v in state.items() if k.startswith(start)}


def prefixed(values: Mapping[str, Tensor], prefix: str) -> State:
    """``values`` with ``prefix.`` put back in front of every name (the inverse of :func:`sub`)."""
    return {f"{prefix}.{k}": v for k, v in values.items()}


def output_and_gradients(module: nn.Module, params: Mapping[str, Tensor], *inputs: Tensor
                         ) -> tuple[Tensor, State]:
    """``y = module(*inputs)`` with ``params`` in place of the module's parameters, and ``∂y/∂φ`` per learner.

    By ``torch.func.grad`` of ``y.sum()``: the learners' computations are disjoint, so with one input per learner
    each learner's slice of the gradient is its own ``∂y/∂φ``.  Works for any module (it compiles inside the
    training engine); a layer with a closed form (``TSK.output_and_gradients``) is cheaper.
    """
    def total(p: Mapping[str, Tensor]) -> tuple[Tensor, Tensor]:
        y = torch.func.functional_call(module, p, inputs)
        return y.sum(), y

    grads, y = torch.func.grad(total, has_aux=True)(dict(params))
    return y, grads


class Agent(nn.Module):
    """Base class: one role for ``learners`` learners; by default a role that does not learn.

    Subclasses implement :meth:`act` and :meth:`greedy`, and, if they learn, set ``learns = True`` and implement
    :meth:`learn` (and :meth:`begin_episode` for schedules).  Everything they keep per learner is a parameter or
    a persistent buffer of the module, so :meth:`state`, checkpoints (``state_dict``) and the engine see it.

    Attributes:
        learns: whether the role learns (the trainer evaluates, snapshots and checkpoints only learning roles).
        controller_prefixes: the state entries that make the greedy controller (a fuzzy actor's parameters, a Q
            table): what the trainer snapshots as a learner's "best controller".
    """

    learns = False
    controller_prefixes: tuple[str, ...] = ("actor.",)

    def __init__(self, learners: int) -> None:
        super().__init__()
        self.learners = learners

    # ------------------------------------------------------------------ the state
    def state(self) -> State:
        """Every per-learner tensor of the agent by name: its parameters and persistent buffers whose first dim is
        the learner dim (the module's own tensors, detached; :meth:`load_state` writes them).  Constants of the
        layers, such as a rule table, have no learner dim and are not state."""
        return {k: v.detach() for k, v in self.state_dict(keep_vars=True).items()
                if v.dim() > 0 and v.shape[0] == self.learners}

    @torch.no_grad()
    def load_state(self, state: Mapping[str, Tensor], mask: Tensor | None = None) -> None:
        """Copy ``state`` (all or some entries) into the module; with ``mask`` (bool ``(L,)``) only those learners."""
        own = self.state_dict(keep_vars=True)
        for name, value in state.items():
            if mask is None:
                own[name].copy_(value)
            else:
                masked_copy_(own[name], value, mask)

    def controller(self, state: Mapping[str, Tensor] | None = None) -> State:
        """The entries of ``state`` (default: the current one) that make the greedy controller, cloned."""
        state = self.state() if state is None else state
        return {k: v.clone() for k, v in state.items() if k.startswith(self.controller_prefixes)}

    def nonfinite(self, state: Mapping[str, Tensor] | None = None) -> dict[str, Tensor]:
        """For each floating state entry, a bool ``(L,)``: True where that learner's value has a NaN or an inf."""
        state = self.state() if state is None else state
        return {k: ~torch.isfinite(v).reshape(v.shape[0], -1).all(1) for k, v in state.items() if v.is_floating_point()}

    # ------------------------------------------------------------------ the pure functions
    def begin_episode(self, state: State, mask: Tensor, episode: Tensor) -> State:
        """The state for the learners in ``mask`` (bool ``(L,)``) as they start episode ``episode`` (``(L,)``,
        1-based); the others unchanged."""
        return state

    def act(self, state: State, obs: Tensor, steps: Tensor) -> Tensor:
        """Exploring action ``(L,)`` for observations ``(L, 4)``; ``steps`` ``(L,)`` counts each learner's ticks
        (the counter of its random numbers)."""
        raise NotImplementedError

    def learn(self, state: State, transition: Transition) -> tuple[State, Tensor]:
        """The state after learning from one tick, and the TD error ``(L,)`` (zeros for a role that does not
        learn).  Learners not in ``transition.active`` keep their state; a non-finite TD error is returned, never
        applied."""
        return state, torch.zeros_like(transition.reward)

    def greedy(self, state: State, obs: Tensor) -> Tensor:
        """Greedy action for observations ``(L, *, 4)`` -> ``(L, *)``."""
        raise NotImplementedError

    def stacked(self, agents: Sequence[Agent]) -> Agent | None:
        """One agent whose ``act`` and ``learn`` serve ``agents`` (``self`` among them: roles of one game played by
        one method) side by side, or None where they cannot share a call (the default).

        The agent returned is a shell for ``len(agents) · L`` learner lanes, lane ``i · L + k`` learner ``k`` of
        ``agents[i]``: its functions take the agents' states concatenated along the learner dim, and every lane
        draws on the random stream of its own agent, so each agent learns exactly what it would alone (the tick
        calls it for a game's :attr:`~fuzzytorch.games.protocol.Game.role_groups`)."""
        return None

    def episode_statistics(self, state: State) -> State:
        """Per-learner sums ``(L,)`` over the current episode's ticks of quantities the agent tracks (for
        diagnosis), by name; the trainer records each divided by the episode's length.  Default: none."""
        return {}

    # ------------------------------------------------------------------ conveniences
    def policy(self, controller: Mapping[str, Tensor] | None = None) -> Policy:
        """Greedy policy ``obs (L, *, 4) -> (L, *)`` with the current state, or with ``controller``'s entries (a
        snapshot from :meth:`controller`) in place of the current ones."""
        state = self.state() if controller is None else {**self.state(), **controller}
        return lambda obs: self.greedy(state, obs)


def masked_copy_(target: Tensor, source: Tensor, mask: Tensor) -> None:
    """``target[k] = source[k]`` for the learners where ``mask`` is True, with no Python loop."""
    with torch.no_grad():
        target.copy_(torch.where(mask.view(-1, *([1] * (target.dim() - 1))), source, target))
