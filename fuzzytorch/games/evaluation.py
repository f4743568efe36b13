"""Greedy evaluation: whole games of any game of the protocol played to their ends, all in one batch.

:func:`greedy_step` is the one tick of the greedy games: every evaluation of the package (the two-car capture times
below, the trainer's selection games and final evaluation, the multi-pursuer game's captures) plays it, eagerly
through :func:`play_games` or compiled by :class:`fuzzytorch.training.greedy.GreedyGames`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import torch
from torch import Tensor

from fuzzytorch.games.core import GameState, PursuitEvasion
from fuzzytorch.games.protocol import select
from fuzzytorch.games.two_cars import TwoCarGame

Policy = Callable[[Tensor], Tensor]


class Played(NamedTuple):
    """Games played to their ends (what :func:`play_games` returns and :func:`greedy_step` carries), every tensor of
    the games' batch shape ``(*B)``: the final state (a game holds still once ended), each role's return (the sum of
    its rewards until the end), whether each game ended by termination (a capture) and by truncation (both can
    hold), and the ticks each game played."""

    state: Any
    returns: dict[str, Tensor]
    terminated: Tensor
    truncated: Tensor
    length: Tensor

    @property
    def done(self) -> Tensor:
        return self.terminated | self.truncated

    @property
    def capture_step(self) -> Tensor:
        """The ticks to each game's termination (its capture), −1 where it did not terminate."""
        return torch.where(self.terminated, self.length, torch.full_like(self.length, -1))


def start_games(game: Any, state: Any) -> Played:
    """The carry of :func:`greedy_step` before the first tick: ``state`` (a game's state of batch ``(*B)``), nothing
    returned yet (in the observations' dtype), nothing ended."""
    obs = game.observe(state)
    first = obs[game.roles[0]]
    batch = first.shape[:-1]
    returns = {role: torch.zeros(batch, dtype=first.dtype, device=first.device) for role in game.roles}
    flags = torch.zeros(batch, dtype=torch.bool, device=first.device)
    return Played(state, returns, flags, flags.clone(), torch.zeros(batch, dtype=torch.int64, device=first.device))


def greedy_step(game: Any, players: dict[str, Policy], shape: tuple[int, ...], played: Played) -> Played:
    """One tick of every game that has not ended; ended games hold still.

    ``players`` maps every role to a policy of observations ``(*shape, n) -> actions (*shape, …)`` (a learner's
    greedy policy ``(L, S, n) -> (L, S)``, a strategy of any batch shape); the games' batch ``(*B)`` is ``shape``
    or its flattening (``game.reset`` of ``L · S`` keys)."""
    state, returns, terminated, truncated, length = played
    done = terminated | truncated
    obs = game.observe(state)
    actions = {}
    for role in game.roles:
        o = obs[role]
        action = players[role](o.reshape(*shape, o.shape[-1]))
        actions[role] = action.reshape(o.shape[:-1] + action.shape[len(shape):])
    result = game.step(state, actions)
    live = ~done
    returns = {role: total + torch.where(live, result.reward[role].to(total.dtype), torch.zeros_like(total))
               for role, total in returns.items()}
    return Played(select(done, state, result.state), returns, terminated | (live & result.terminated),
                  truncated | (live & result.truncated), length + live.to(length.dtype))


def play_games(game: Any, state: Any, players: dict[str, Policy], shape: tuple[int, ...], max_steps: int,
               record: Callable[[Any], None] | None = None) -> Played:
    """Plays the games of ``state`` greedily (:func:`greedy_step`, under ``torch.no_grad()``) until every one has
    ended or ``max_steps`` ticks have passed, eagerly; ``record(state)`` is called with the start and after each
    tick (paths)."""
    played = start_games(game, state)
    if record is not None:
        record(played.state)
    with torch.no_grad():
        for _ in range(max_steps):
            played = greedy_step(game, players, shape, played)
            if record is not None:
                record(played.state)
            if bool(played.done.all()):
                break
    return played


class Paths(NamedTuple):
    """The positions of both cars, each ``(*B, n + 1, 2)`` for ``n`` steps played (index 0 is the start);
    a game that ended holds its final positions."""

    pursuer: Tensor
    evader: Tensor


def capture_times(
    game: PursuitEvasion,
    pursuer_policy: Policy,
    evader_policy: Policy,
    starts: Tensor | Sequence[Sequence[float]],
    return_paths: bool = False,
    learners: int | None = None,
    dtype: torch.dtype | None = None,
    device: torch.device | str | None = None,
) -> Any:
    """Plays one game per evader start, all in lockstep, and returns the capture times in seconds.

    The loop runs over time steps (at most ``game.max_steps``), never over games; it stops early once every
    game has ended. Policies are called under ``torch.no_grad()`` on observations ``(*B, 4)``.

    Args:
        game: the game.
        pursuer_policy, evader_policy: callables ``obs (*B, 4) -> steering (*B)``, e.g. the classical ones
            (:func:`classical_policies`) or learned controllers.
        starts: evader starts ``(S, 2)``, or any ``(*B, 2)``.
        return_paths: also return the cars' positions (:class:`Paths`).
        learners: if given, the batch becomes ``(learners, *B)``: every start is played once per learner, so a
            policy that carries a leading learner dimension ``L`` maps ``(L, S, 4) -> (L, S)``.
        dtype, device: of the games; by default those of ``starts`` if it is a floating tensor, else float64
            (which reproduces the paper's tables exactly) on the CPU. A learned policy must accept them.

    Returns:
        Nested lists of the batch shape (``[S]`` or ``[L][S]``) holding the capture time in seconds, an exact
        multiple of ``T`` rounded to 10 decimals, or ``None`` where the evader was not caught in time; with
        ``return_paths``, the pair ``(times, paths)``.

    Example:
        >>> from fuzzytorch.games import PursuitEvasion, classical_policies
        >>> game = PursuitEvasion()
        >>> capture_times(game, *classical_policies(game), [(-6, 7), (-7, -7), (2, 4), (3, -8)])
        [9.6, 10.4, 4.5, 8.5]
    """
    if dtype is None:
        given = isinstance(starts, Tensor) and starts.is_floating_point()
        dtype = starts.dtype if given else torch.float64
    starts = torch.as_tensor(starts, dtype=dtype, device=device)
    if starts.ndim < 1 or starts.shape[-1] != 2:
        raise ValueError(f"starts must have shape (*B, 2), got {tuple(starts.shape)}")
    if learners is not None:
        if learners < 1:
            raise ValueError(f"learners must be >= 1, got {learners}")
        starts = starts.expand(learners, *starts.shape)

    positions: list[tuple[Tensor, Tensor]] = []
    two_cars = TwoCarGame(game, starts=((0.0, 0.0),), dtype=dtype)  # (the rules under the protocol)
    players = {"pursuer": pursuer_policy, "evader": evader_policy}
    played = play_games(two_cars, game.initial_state(starts), players, tuple(starts.shape[:-1]), game.max_steps,
                        (lambda state: positions.append(_positions(state))) if return_paths else None)
    capture_step = played.capture_step
    times = to_seconds(capture_step.tolist(), game.time_step)
    if not return_paths:
        return times
    pursuer = torch.stack([p for p, _ in positions], dim=-2)
    evader = torch.stack([e for _, e in positions], dim=-2)
    return times, Paths(pursuer, evader)


def _positions(state: GameState) -> tuple[Tensor, Tensor]:
    return torch.stack((state.x_p, state.y_p), dim=-1), torch.stack((state.x_e, state.y_e), dim=-1)


def to_seconds(steps: Any, time_step: float) -> Any:
    """Capture steps (nested lists; −1: none) as seconds rounded to 10 decimals, None where there was no capture."""
    if isinstance(steps, list):
        return [to_seconds(s, time_step) for s in steps]
    return None if steps < 0 else round(steps * time_step, 10)
