"""The game protocol: what the tick, the engine, the trainer, the evaluation and the Gymnasium/PettingZoo adapters
know of a game.

A game is a frozen object of Python numbers (its parameters, validated at construction) whose methods are pure
functions of a state — a ``NamedTuple`` of tensors, each with the batch (the learners) as its first dimension —
with no branch on a tensor's value and no host sync, so that the engine compiles a tick of any game::

    state = game.reset(keys, episode)                  # episode `episode` of each learner, from its own key
    obs = game.observe(state)                          # {role: (L, n_obs)}
    result = game.step(state, {role: action, ...})     # StepResult: next state, rewards, ends, applied actions
    state = select(done, game.reset(keys, episode + 1), result.state)   # restarts by mask, never by a loop

Any number of roles; each role has an observation space (names and ranges, from which a fuzzy agent builds its
input sets) and an action space (continuous bounds, or ``n`` discrete actions).  A continuous action is ``(L,)``
for a one-dimensional space (every game here) and ``(L, A)`` otherwise; a discrete action is an int64 ``(L,)``.
A game may also name ``role_groups``, tuples of roles with the same spaces (the pursuers of ``game=multi_pursuer``),
which the tick plays stacked where one method's agents play them (:class:`~fuzzytorch.training.tick.Tick`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol, runtime_checkable

import torch
from torch import Tensor


@dataclass(frozen=True)
class Box:
    """A continuous space: one named coordinate per entry, with its bounds (``±inf`` where unbounded).

    ``low``/``high`` of an observation are the range a fuzzy agent spreads its sets over by default; give a
    finite ``typical`` range where the bounds are infinite (e.g. a velocity).  ``angles`` names angles a fuzzy
    agent may see in place of their sine and cosine, ``(name, sine's name, cosine's name)`` each, as
    ``atan2(sin, cos)`` (:func:`~fuzzytorch.agents.inputs.fuzzy_inputs`; Pendulum's ``theta``): not coordinates of
    the space, which stays the game's observation.
    """

    names: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]
    typical: tuple[tuple[float, float], ...] | None = None
    angles: tuple[tuple[str, str, str], ...] = ()

    def __post_init__(self) -> None:
        n = len(self.names)
        if len(self.low) != n or len(self.high) != n:
            raise ValueError(f"Box needs one low and one high per name ({n}), got {len(self.low)} and {len(self.high)}")
        if any(not lo < hi for lo, hi in zip(self.low, self.high, strict=True)):
            raise ValueError(f"Box needs low < high for every coordinate, got low={self.low}, high={self.high}")
        if self.typical is not None and len(self.typical) != n:
            raise ValueError(f"Box.typical needs one (low, high) per name ({n}), got {len(self.typical)}")
        for angle in self.angles:
            if (len(angle) != 3 or angle[0] in self.names or any(a not in self.names for a in angle[1:])
                    or angle[1] == angle[2] or [a[0] for a in self.angles].count(angle[0]) > 1):
                raise ValueError(f"Box.angles needs (name, sine's name, cosine's name) with a new name of its own and "
                                 f"two different names of {list(self.names)}, got {angle}")

    @property
    def shape(self) -> tuple[int]:
        return (len(self.names),)

    def ranges(self) -> tuple[tuple[float, float], ...]:
        """The finite range of each coordinate: ``typical`` where given, else the bounds (which must be finite)."""
        if self.typical is not None:
            return self.typical
        bounds = tuple(zip(self.low, self.high, strict=True))
        if not all(math.isfinite(lo) and math.isfinite(hi) for lo, hi in bounds):
            raise ValueError(f"the space {self.names} has infinite bounds {bounds} and no typical ranges")
        return bounds


@dataclass(frozen=True)
class Discrete:
    """``n`` discrete actions ``0 … n-1`` (names optional, for printing rules)."""

    n: int
    names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if isinstance(self.n, bool) or not isinstance(self.n, int) or self.n < 1:
            raise ValueError(f"Discrete.n must be an integer >= 1, got {self.n!r}")
        if self.names is not None and len(self.names) != self.n:
            raise ValueError(f"Discrete needs {self.n} names, got {len(self.names)}")


class StepResult(NamedTuple):
    """What :meth:`Game.step` returns; every tensor ``(L,)`` (an applied action like the action).

    ``terminated`` is an end of the game itself (capture, a pole that fell, a goal reached); ``truncated`` a time
    limit reached without termination (never both).  ``applied`` is each role's action as the game applied it
    (clipped to its bounds): what a critic should see.
    """

    state: Any
    reward: dict[str, Tensor]
    terminated: Tensor
    truncated: Tensor
    applied: dict[str, Tensor]


@runtime_checkable
class Game(Protocol):
    """The protocol every game implements (see the module docstring)."""

    roles: tuple[str, ...]

    def observation_space(self, role: str) -> Box: ...

    def action_space(self, role: str) -> Box | Discrete: ...

    def reset(self, keys: Tensor, episode: Tensor) -> Any:
        """Fresh games ``(L,)``: learner ``k``'s start of episode ``episode[k]``, a pure function of its key
        ``keys[k]`` (:func:`fuzzytorch.rng.learner_keys`) and that counter."""
        ...

    def observe(self, state: Any) -> dict[str, Tensor]: ...

    def step(self, state: Any, actions: dict[str, Tensor]) -> StepResult: ...


def select(mask: Tensor, if_true: Any, if_false: Any) -> Any:
    """Field-wise ``torch.where(mask, a, b)`` over two states of the same game (``mask`` ``(L,)``, broadcast over
    each field's trailing dims): restarts by mask, and finished games that hold still."""
    def pick(a: Tensor, b: Tensor) -> Tensor:
        return torch.where(mask.view(mask.shape + (1,) * (a.dim() - mask.dim())), a, b)

    return type(if_false)(*(pick(a, b) for a, b in zip(if_true, if_false, strict=True)))
