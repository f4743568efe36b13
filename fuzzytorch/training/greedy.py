"""The greedy games of a run — the periodic selection games and the final evaluation — as one batched game of all
learners × all starts, compiled like the engine's ticks.

Every evaluation plays :func:`~fuzzytorch.games.evaluation.greedy_step` (the one greedy tick of the package) over
``L × S`` games: eagerly (:func:`~fuzzytorch.games.evaluation.play_games`, ``train.compile=false``, a game that is
not a torch function, a method trained outside the engine), or compiled: the tick inside ``torch.while_loop``,
one call that plays every game to its end, exported and compiled by AOTInductor through the engine's compile cache
(:func:`~fuzzytorch.training.compile_cache.ahead_of_time`: a warm process loads the package, no tracing), else
by ``torch.compile(fullgraph=True, dynamic=False)``, else eagerly (each fallback with a warning).

**Batch invariance.**  The compiled games run on :func:`~fuzzytorch.training.engine.padded_lanes` ``(L)`` learner
lanes × ``padded_lanes(S)`` starts (the padding: copies of learner 0 and of start 0, whose games are dropped), the
games learner-major, so every game goes through the same full-width vector code whatever ``L``; the starts are
built once for ``S`` games and repeated for every learner.  Learner ``k``'s scores are then bit for bit those of
the single run of seed ``seed + k`` (``tests/test_greedy.py``), and equal the eager ones to float rounding.  With
the starts padded to 16, a run's selection starts (16 or 10) and its final evaluation starts (4) share one compile.

A learner's policy enters as :class:`GreedyPolicy` (its agent and the state it plays with), so that its state is an
input of the compiled call (every round a new snapshot, the same code); a strategy (a role that does not learn) is
a plain function, compiled into the call.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Callable, Hashable, Mapping
from typing import Any

import torch
from torch import Tensor
from torch.utils._pytree import tree_flatten, tree_map, tree_unflatten

from fuzzytorch.agents.base import Agent, State
from fuzzytorch.games.evaluation import Played, greedy_step, play_games, start_games
from fuzzytorch.training import compile_cache
from fuzzytorch.training.engine import AOT_OPTIONS, COMPILE_OPTIONS, _cacheable_while_loop, _own_code, padded_lanes

log = logging.getLogger("fuzzytorch")

_SHARED: dict[Hashable, Callable[..., Any]] = {}  # share key -> the greedy games the first trainer compiled
MAX_SHARED = 32  # compiled games a process keeps for later trainers (the oldest goes first)


class GreedyPolicy:
    """Role's greedy policy ``obs (L, S, n) -> action (L, S)``: ``agent.greedy(state, obs)`` with ``state`` (every
    learner's, ``(L, …)`` tensors; the agent's current state, a snapshot's controller in place of its own)."""

    def __init__(self, agent: Agent, state: State) -> None:
        self.agent, self.state = agent, dict(state)

    @classmethod
    def of(cls, agent: Agent, controller: State | None = None) -> GreedyPolicy:
        """``agent``'s greedy policy with its current state, or with ``controller`` (a snapshot of
        :meth:`~fuzzytorch.agents.base.Agent.controller`) in place of its controller."""
        return cls(agent, agent.state() if controller is None else {**agent.state(), **controller})

    def __call__(self, obs: Tensor) -> Tensor:
        return self.agent.greedy(self.state, obs)


class GreedyGames:
    """Plays ``L × S`` greedy games to their ends, compiled on padded lanes or eagerly; see the module docstring.

    Args:
        learners: ``L``.
        compile: compiled (after a failed compile: eager from then on).
        lanes_agents: ``lanes -> {role: agent}``, the learners' agents built for ``lanes`` learners (the compiled
            games call their ``greedy``; the agents are shells, every tensor comes from the :class:`GreedyPolicy`).
        share: what the agents compute besides their state (the trainer's configuration without the seed, the
            learner count and the budget; as the engine's ``share``): the greedy games of one process with equal
            keys, lanes and starts call one compiled game (a batch and its single runs, a paused run and its
            resume).

    Attributes:
        compile_seconds: the wall time of the compiled calls that compiled (tracing and compiling).
        compiles: the games this object compiled (not those it found compiled).
    """

    def __init__(self, learners: int, compile: bool = False,
                 lanes_agents: Callable[[int], Mapping[str, Agent]] | None = None, share: Hashable | None = None
                 ) -> None:
        self.learners = learners
        self.compiled = bool(compile) and lanes_agents is not None
        self.lanes = padded_lanes(learners)
        self.share = share
        self._lanes_agents = lanes_agents
        self._agents: Mapping[str, Agent] | None = None
        self._functions: dict[Hashable, Callable[..., Any]] = {}
        self.compile_seconds, self.compiles = 0.0, 0

    @torch.no_grad()
    def play(self, game: Any, starts: Any, players: Mapping[str, Callable[[Tensor], Tensor]],
             max_steps: int) -> Played:
        """The games from ``starts`` (a state of ``game`` of batch ``(S,)``), each played by every learner, to their
        ends (at most ``max_steps`` ticks): every tensor of the result ``(L, S, …)``.

        ``players`` maps every role of the game to a :class:`GreedyPolicy` (a learner's) or a strategy."""
        S = int(tree_flatten(starts)[0][0].shape[0])
        if self.compiled and any(isinstance(p, GreedyPolicy) for p in players.values()):  # (strategies only: eager)
            played = self._play_compiled(game, starts, players, max_steps, S)
            if played is not None:
                return played
        L = self.learners
        state = tree_map(lambda x: _repeat(x, L), starts)
        played = play_games(game, state, dict(players), (L, S), max_steps)
        return tree_map(lambda x: x.reshape(L, S, *x.shape[1:]), played)

    # ------------------------------------------------------------------ compiled
    def _play_compiled(self, game: Any, starts: Any, players: Mapping[str, Any], max_steps: int,
                       S: int) -> Played | None:
        L, lanes, width = self.learners, self.lanes, padded_lanes(S)
        if self._agents is None:
            self._agents = self._lanes_agents(lanes)
        learned = sorted(role for role, p in players.items() if isinstance(p, GreedyPolicy))
        strategies = {role: p for role, p in players.items() if role not in learned}
        # every learner's state on the lanes (copies of learner 0 after it), every start of the batch after start 0's
        states = {role: {k: _pad(v, lanes) for k, v in players[role].state.items()} for role in learned}
        start = tree_map(lambda x: _repeat(_pad(x, width), lanes), starts)
        state_leaves, state_spec = tree_flatten(states)
        carry, carry_spec = tree_flatten(start_games(game, start))
        # (contiguous: a package is compiled for its inputs' strides, which its key names)
        inputs, n = [x.contiguous() for x in (*state_leaves, *carry)], len(state_leaves)
        # (the strategies by name and the game by value where shared: equal configurations play equal games)
        plays = (tuple(learned), max_steps, state_spec, carry_spec, tuple((x.shape, x.dtype) for x in inputs))
        key = ((id(game), tuple((role, id(p)) for role, p in sorted(strategies.items())), plays) if self.share is None
               else (self.share, _by_value(game), tuple((r, _name(p)) for r, p in sorted(strategies.items())), plays))
        function = self._functions.get(key) or _SHARED.get(key)
        fresh = function is None
        if fresh:
            agents, shape = self._agents, (lanes, width)

            def games(*leaves: Tensor) -> tuple[Tensor, ...]:
                states = tree_unflatten(list(leaves[:n]), state_spec)
                players_in = {**strategies, **{role: _greedy(agents[role], states[role]) for role in learned}}

                def cond(k: Tensor, *carry: Tensor) -> Tensor:
                    return (k < max_steps) & ~tree_unflatten(list(carry), carry_spec).done.all()

                def body(k: Tensor, *carry: Tensor) -> tuple[Tensor, ...]:
                    step = greedy_step(game, players_in, shape, tree_unflatten(list(carry), carry_spec))
                    return (k + 1, *tree_flatten(step)[0])

                k = torch.zeros((), dtype=torch.int64, device=leaves[0].device)
                return torch.while_loop(cond, body, (k, *leaves[n:]))[1:]

            log.info("greedy games: compiling %d learners x %d starts (%d lanes x %d)", L, S, lanes, width)
            began = time.perf_counter()
            # (kept across processes only where the games are named by value: a shared configuration)
            function = compile_cache.ahead_of_time(
                games, inputs, None if self.share is None else ("greedy games", key),
                [game, *agents.values(), *strategies.values()], AOT_OPTIONS, "greedy games")
            if function is None:
                function = torch.compile(_own_code(games), fullgraph=True, dynamic=False, options=COMPILE_OPTIONS)
        # (torch.compile's graph cache needs the loop marked cacheable; a loaded package needs nothing)
        tracing = _cacheable_while_loop() if getattr(function, "loader", None) is None else contextlib.nullcontext()
        try:
            with tracing:
                out = function(*inputs)
        except Exception as error:  # as the engine: the same games, eagerly
            if fresh and getattr(function, "loader", None) is not None:  # a package that cannot run: never again
                log.warning("greedy games: the compiled package failed when called (%s: %s); compiling them just in "
                            "time", type(error).__name__, error)
                compile_cache.forget(function)
                function = torch.compile(_own_code(games), fullgraph=True, dynamic=False, options=COMPILE_OPTIONS)
                try:
                    with _cacheable_while_loop():
                        out = function(*inputs)
                except Exception as again:
                    error = again
                else:
                    error = None
            if error is not None:
                log.warning("greedy games: torch.compile failed (%s: %s); playing them eagerly",
                            type(error).__name__, error)
                self.compiled = False
                return None
        if fresh:
            self.compile_seconds += time.perf_counter() - began
            self.compiles += 1
            if self.share is not None:
                while len(_SHARED) >= MAX_SHARED:
                    del _SHARED[next(iter(_SHARED))]
                _SHARED[key] = function
        self._functions[key] = function
        played = tree_unflatten(list(out), carry_spec)
        return tree_map(lambda x: x.reshape(lanes, width, *x.shape[1:])[:L, :S], played)


def _by_value(game: Any) -> Hashable:
    """A game as a key: itself where it hashes (a frozen dataclass of numbers), else its identity."""
    try:
        hash(game)
    except TypeError:
        return id(game)
    return game


def _name(strategy: Any) -> str:
    return f"{getattr(strategy, '__module__', '')}.{getattr(strategy, '__qualname__', type(strategy).__qualname__)}"


def _greedy(agent: Agent, state: State) -> Callable[[Tensor], Tensor]:
    return lambda obs: agent.greedy(state, obs)


def _pad(x: Tensor, rows: int) -> Tensor:
    """``x`` ``(n, …)`` with ``rows − n`` copies of ``x[0]`` appended."""
    return x if x.shape[0] == rows else torch.cat([x, x[:1].expand(rows - x.shape[0], *x.shape[1:])])


def _repeat(x: Tensor, learners: int) -> Tensor:
    """``x`` ``(S, …)`` for every learner: ``(L · S, …)``, learner-major."""
    return x.unsqueeze(0).expand(learners, *x.shape).reshape(learners * x.shape[0], *x.shape[1:]).contiguous()
