"""The game of two cars as an implementation of the game protocol (:mod:`fuzzytorch.games.protocol`).

:class:`~fuzzytorch.games.core.PursuitEvasion` holds the rules (pure functions of a :class:`GameState` of any batch
shape); :class:`TwoCarGame` adds what the protocol asks of a game: the roles ``("pursuer", "evader")``, their
observation and action spaces, and a start of every episode drawn from the training starts by each learner's own
key.  It computes nothing itself, so a run through the protocol plays the same numbers as the rules do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from fuzzytorch import rng
from fuzzytorch.games.core import PLAYERS, GameState, PursuitEvasion
from fuzzytorch.games.protocol import Box, StepResult

# The observations by the paper's symbols (δ, δ̇, D, ψ), the names a fuzzy agent's rules print (`PursuitEvasion.observe`
# gives them in this order: delta, delta_rate, distance, relative_heading).
NAMES = ("delta", "delta_dot", "D", "psi")
# The span of the fuzzy sets a learner starts from on each observation, by default: the paper's initial sets (δ at
# (−1, 0, 1) rad, δ̇ at (−2, 0, 2) rad/s, §6.2); the distance's span is the game's `distance_range`.
INITIAL_SET_SPANS = {"delta": (-1.0, 1.0), "delta_dot": (-2.0, 2.0), "psi": (-math.pi, math.pi)}


@dataclass(frozen=True)
class TwoCarGame:
    """The two-car game under the protocol, for ``L`` learners each playing its own game.

    Args:
        rules: the game's parameters and rules.
        starts: the training starts of the evader ``((x, y), …)``: learner ``k`` starts episode ``i`` at
            ``starts[randint(keys[k], EVADER_START, i)]`` (§6: "randomly chosen from a set of 64 positions").
        dtype: of the games' tensors (float64 reproduces the paper's tables exactly).
        distance_input: the roles whose fuzzy agents also see the distance ``D`` (§8's future work).
        distance_range: the span ``[0, distance_range]`` of the sets over ``D`` (m); default: ``2 d`` (eq. (46)).

    The rules' parameters read through: ``TwoCarGame(...).max_steps`` is ``rules.max_steps``.

    Example:
        >>> game = TwoCarGame(PursuitEvasion(), starts=((-6.0, 7.0), (2.0, 4.0)))
        >>> state = game.reset(rng.learner_keys(0, 3), torch.ones(3, dtype=torch.int64))
        >>> sorted(game.observe(state)), game.observe(state)["pursuer"].shape
        (['evader', 'pursuer'], torch.Size([3, 4]))
    """

    rules: PursuitEvasion
    starts: tuple[tuple[float, float], ...]
    dtype: torch.dtype = torch.float64
    distance_input: tuple[str, ...] = ()
    distance_range: float | None = None

    roles = PLAYERS

    def __post_init__(self) -> None:
        starts = tuple((float(x), float(y)) for x, y in self.starts)
        if not starts:
            raise ValueError("starts must hold at least one evader start (x, y)")
        object.__setattr__(self, "starts", starts)
        object.__setattr__(self, "distance_input", tuple(self.distance_input))
        if self.distance_range is None:
            object.__setattr__(self, "distance_range", 2.0 * self.rules.turn_distance)

    def __getattr__(self, name: str) -> Any:  # the rules' parameters (max_steps, time_step, turn_distance, …)
        if name.startswith("__") or name == "rules":  # (unpickling: before the fields are set)
            raise AttributeError(name)
        return getattr(self.rules, name)

    # ------------------------------------------------------------------ spaces
    def observation_space(self, role: str) -> Box:
        """``(delta, delta_dot, D, psi)``: δ, δ̇, the distance and the relative heading (see
        :meth:`PursuitEvasion.observe`); the typical ranges are the spans of the paper's initial sets (and
        ``[0, distance_range]`` for ``D``)."""
        _check_role(role)
        T = self.rules.time_step
        spans = {**INITIAL_SET_SPANS, "D": (0.0, self.distance_range)}
        return Box(NAMES, (-math.pi, -math.pi / T, 0.0, -math.pi), (math.pi, math.pi / T, math.inf, math.pi),
                   typical=tuple(spans[name] for name in NAMES))

    def mirrored(self, role: str) -> tuple[bool, ...]:
        """Which observations the game's mirror symmetry (reflection about the line of sight) flips: all but
        ``D``; the steering flips too."""
        _check_role(role)
        return (True, True, False, True)

    def action_space(self, role: str) -> Box:
        """The steering angle ``u`` (rad) within the role's limit."""
        limit = self.rules.max_steer(role)
        return Box(("steer",), (-limit,), (limit,))

    def agent_inputs(self, role: str) -> tuple[str, ...]:
        """The observations a fuzzy agent of ``role`` sees by default: ``(delta, delta_dot)`` (§5.1), and the
        distance ``D`` for the roles of ``distance_input``."""
        _check_role(role)
        return ("delta", "delta_dot", "D") if role in self.distance_input else ("delta", "delta_dot")

    # ------------------------------------------------------------------ the pure functions
    def start_positions(self, keys: Tensor, episode: Tensor) -> Tensor:
        """The evader start ``(*B, 2)`` of episode ``episode`` (``(*B,)``) of each learner (key ``keys``)."""
        starts = torch.tensor(self.starts, dtype=self.dtype, device=keys.device)
        return starts[rng.randint(keys, rng.EVADER_START, episode, len(self.starts))]

    def reset(self, keys: Tensor, episode: Tensor) -> GameState:
        return self.rules.initial_state(self.start_positions(keys, episode))

    def observe(self, state: GameState) -> dict[str, Tensor]:
        obs_p, obs_e = self.rules.observe_both(state)
        return {"pursuer": obs_p, "evader": obs_e}

    def step(self, state: GameState, actions: dict[str, Tensor]) -> StepResult:
        result = self.rules.step(state, actions["pursuer"], actions["evader"])
        return StepResult(result.state, {"pursuer": result.reward_p, "evader": -result.reward_p}, result.terminated,
                          result.truncated, {"pursuer": result.u_p_applied, "evader": result.u_e_applied})


def _check_role(role: str) -> None:
    if role not in PLAYERS:
        raise ValueError(f"role must be one of {list(PLAYERS)}, got {role!r}")
