"""The pursuit-evasion game of two cars (Desouky & Schwartz 2011, sections 4 and 6.1), batched and pure.

Everything here is a pure function of tensors: no method mutates its object, branches on a tensor's value or
syncs with the host, so a tick can be traced by ``torch.compile(fullgraph=True)`` and run for any number of
games in lockstep. The batch shape ``(*B)`` is whatever the evader starts have, less their last dimension.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import torch
from torch import Tensor

from fuzzytorch._checks import check_positive

PLAYERS = ("pursuer", "evader")
CASES = (1, 2, 3)
CAPTURE_TESTS = ("sampled", "swept")
OBSERVATION_NAMES = ("delta", "delta_rate", "distance", "relative_heading")


def wrap_angle(angle: Tensor) -> Tensor:
    """Wraps angles to ``[-pi, pi)``.

    Example:
        >>> wrap_angle(torch.tensor(3 * math.pi / 2))
        tensor(-1.5708)
    """
    return torch.remainder(angle + math.pi, 2.0 * math.pi) - math.pi


def min_turning_radius(wheelbase: float, max_steer: float) -> float:
    """The minimum turning radius ``L / tan(u_max)`` of a car, eq. (16)."""
    return wheelbase / math.tan(max_steer)


def car_step(
    x: Tensor,
    y: Tensor,
    heading: Tensor,
    steer: Tensor,
    speed: float,
    wheelbase: float,
    time_step: float,
    slow_when_turning: bool = False,
) -> tuple[Tensor, Tensor, Tensor]:
    """Advances one car by one sampling period with the kinematics of eq. (15), or of eqs. (42)-(43).

    Semi-implicit Euler, heading first: ``theta += T*v/L*tan(u); x += T*v*cos(theta); y += T*v*sin(theta)``
    with the new heading. This is the integration that reproduces the paper's Table II exactly (explicit
    Euler, RK4 or exact arcs do not).

    Args:
        x, y, heading: the car's position (m) and heading (rad), any shape.
        steer: the steering angle (rad), already within the car's limit, broadcastable to ``x``.
        speed: the speed ``V`` (m/s).
        wheelbase: the wheelbase ``L`` (m).
        time_step: the sampling period ``T`` (s).
        slow_when_turning: if True the car runs at ``v = V cos(u)`` (case 2, eq. (43)), else at ``V``.

    Returns:
        The new ``(x, y, heading)``.
    """
    if slow_when_turning:
        distance = (time_step * speed) * torch.cos(steer)  # eq. (43): v = V cos(u), times T
        heading = heading + distance * torch.tan(steer) / wheelbase  # eq. (42)
    else:
        heading = heading + (time_step * speed / wheelbase) * torch.tan(steer)  # eq. (15)
        distance = time_step * speed
    x = x + distance * torch.cos(heading)  # eqs. (15), (42)
    y = y + distance * torch.sin(heading)
    return x, y, heading


class GameState(NamedTuple):
    """The state of a batch of games; every field has the batch shape ``(*B)``.

    ``delta_p_prev`` and ``delta_e_prev`` are each player's line-of-sight error (eq. (18)) at the previous
    tick, kept to form the rate ``(wrap(delta_t - delta_{t-1})) / T``; at a reset they equal the current
    errors, so the rate is 0 at the first step. ``steps`` (int64) counts the ticks played since the reset.
    """

    x_p: Tensor
    y_p: Tensor
    theta_p: Tensor
    x_e: Tensor
    y_e: Tensor
    theta_e: Tensor
    delta_p_prev: Tensor
    delta_e_prev: Tensor
    steps: Tensor


class StepResult(NamedTuple):
    """What :meth:`PursuitEvasion.step` returns; every tensor has the batch shape ``(*B)``.

    ``reward_p`` is the pursuer's reward, eq. (37); the evader's is ``-reward_p``. ``terminated`` means
    capture during this tick; ``truncated`` means the time limit was reached without capture (the two are
    never both True). ``u_p_applied`` and ``u_e_applied`` are the steering angles after clipping to the
    cars' limits.
    """

    state: GameState
    reward_p: Tensor
    terminated: Tensor
    truncated: Tensor
    u_p_applied: Tensor
    u_e_applied: Tensor


def select_state(mask: Tensor, if_true: GameState, if_false: GameState) -> GameState:
    """Field-wise ``torch.where(mask, if_true, if_false)``: picks, game by game, one of two states.

    Used to reset some games (:meth:`PursuitEvasion.reset`) and to make finished games hold still:
    ``state = select_state(done, state, game.step(state, u_p, u_e).state)``.
    """
    return GameState(*(torch.where(mask, a, b) for a, b in zip(if_true, if_false, strict=True)))


def _check_steer(name: str, value: float) -> float:
    value = float(value)
    if not 0.0 < value < math.pi / 2:
        raise ValueError(f"{name} must be in (0, pi/2) rad, got {value}")
    return value


def _check_finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


@dataclasses.dataclass(frozen=True)
class PursuitEvasion:
    r"""The pursuit-evasion game of two cars of Desouky & Schwartz (2011), for a batch of games.

    A fast pursuer chases a slower but more manoeuvrable evader. Both are cars with the kinematics of eq. (15)
    (cases 1 and 3) or of eqs. (42)-(43), where a car slows to ``V cos(u)`` while it turns (case 2). Case 3 is
    case 1's game in which both players learn; the game itself does not know who learns.

    The object holds only Python numbers (the parameters, validated here); its methods are pure functions of
    :class:`GameState` tensors of any batch shape ``(*B)``, with the dtype and device of the evader starts
    (float64 reproduces the paper's tables exactly; float32 works too).

    ## Action
    Each player's action is a steering angle ``u`` (rad), a tensor broadcastable to ``(*B)``. :meth:`step`
    clips it to ``[-u_max, u_max]`` (eq. (15)'s constraint) and returns the applied value.

    | player  | min       | max      | default limit |
    |---------|-----------|----------|---------------|
    | pursuer | -u_p,max  | u_p,max  | 0.5 rad       |
    | evader  | -u_e,max  | u_e,max  | 1.0 rad       |

    ## Observation
    :meth:`observe` gives each player a tensor ``(*B, 4)``:

    | index | name               | meaning                                                  | min   | max  |
    |-------|--------------------|----------------------------------------------------------|-------|------|
    | 0     | `delta`            | LOS angle (atan2, pursuer to evader) - own heading, (18) | -pi   | pi   |
    | 1     | `delta_rate`       | ``wrap(delta_t - delta_{t-1}) / T``, 0 at the first step | -pi/T | pi/T |
    | 2     | `distance`         | ``D`` between the cars, eq. (34)                         | 0     | inf  |
    | 3     | `relative_heading` | ``wrap(theta_other - theta_self)`` (eq. (45) needs it)   | -pi   | pi   |

    Angles are wrapped to ``[-pi, pi)``.

    ## Reward
    The pursuer gets ``r = (D_t - D_{t+1}) / ((V_p + V_e) T)``, eqs. (34)-(37), in ``[-1, 1]``; the evader
    gets ``-r``.

    ## Starting state
    The pursuer at ``pursuer_start`` (default ``(0, 0)``) with heading ``pursuer_heading`` (0); the evader at
    the given start with heading ``evader_heading`` (0), section 6.1.

    ## Episode end
    Both controls are computed from the state at ``t``; each car then moves one semi-implicit Euler step
    (:func:`car_step`). The game is *terminated* (capture) when the distance after the step is below
    ``capture_radius``, eq. (19) (``capture="sampled"``), or, with ``capture="swept"``, when the closest
    approach of the two cars during the step, each moving on the straight line between its two samples, is
    below it (a continuous-time test: a pursuer that passes through the capture disc between two samples
    captures); the capture time is the number of steps taken times ``T`` (the detecting step counts). It is
    *truncated* when ``max_steps`` steps (60 s) pass without capture. Stepping a finished game is the caller's
    business: it goes on moving (see :func:`select_state` to hold it still, or
    :meth:`reset`).

    Args:
        case: 1 (evader runs along the LOS), 2 (cars slow when turning, eqs. (42)-(43)) or 3 (both learn;
            case 1's game).
        pursuer_speed, evader_speed: ``V_p``, ``V_e`` (m/s), > 0.
        pursuer_wheelbase, evader_wheelbase: ``L_p``, ``L_e`` (m), > 0.
        pursuer_max_steer, evader_max_steer: ``u_p,max``, ``u_e,max`` (rad), in ``(0, pi/2)``.
        time_step: the sampling period ``T`` (s), > 0.
        capture_radius: ``l`` (m), > 0.
        max_steps: the steps in a game (600 = 60 s), >= 1.
        pursuer_start: the pursuer's initial ``(x, y)`` (m).
        pursuer_heading, evader_heading: initial headings (rad).
        capture: "sampled" (the distance at the samples, eq. (19)) or "swept" (the closest approach within
            each step, linear between the samples).

    Examples:
        >>> game = PursuitEvasion()
        >>> state = game.initial_state(torch.tensor([[-6.0, 7.0], [2.0, 4.0]], dtype=torch.float64))
        >>> obs_p = game.observe(state, "pursuer")          # (2, 4)
        >>> result = game.step(state, obs_p[..., 0], torch.zeros(2, dtype=torch.float64))
        >>> result.reward_p.shape
        torch.Size([2])
    """

    case: int = 1
    pursuer_speed: float = 2.0
    pursuer_wheelbase: float = 0.3
    pursuer_max_steer: float = 0.5
    evader_speed: float = 1.0
    evader_wheelbase: float = 0.3
    evader_max_steer: float = 1.0
    time_step: float = 0.1
    capture_radius: float = 0.1
    max_steps: int = 600
    pursuer_start: tuple[float, float] = (0.0, 0.0)
    pursuer_heading: float = 0.0
    evader_heading: float = 0.0
    capture: str = "sampled"

    def __post_init__(self) -> None:
        if isinstance(self.case, bool) or self.case not in CASES:
            raise ValueError(f"case must be one of {{1, 2, 3}}, got {self.case!r}")
        if self.capture not in CAPTURE_TESTS:
            raise ValueError(f"capture must be one of {list(CAPTURE_TESTS)}, got {self.capture!r}")
        checked = {
            "pursuer_speed": check_positive("pursuer_speed", self.pursuer_speed),
            "evader_speed": check_positive("evader_speed", self.evader_speed),
            "pursuer_wheelbase": check_positive("pursuer_wheelbase", self.pursuer_wheelbase),
            "evader_wheelbase": check_positive("evader_wheelbase", self.evader_wheelbase),
            "pursuer_max_steer": _check_steer("pursuer_max_steer", self.pursuer_max_steer),
            "evader_max_steer": _check_steer("evader_max_steer", self.evader_max_steer),
            "time_step": check_positive("time_step", self.time_step),
            "capture_radius": check_positive("capture_radius", self.capture_radius),
            "pursuer_heading": _check_finite("pursuer_heading", self.pursuer_heading),
            "evader_heading": _check_finite("evader_heading", self.evader_heading),
        }
        if isinstance(self.max_steps, bool) or int(self.max_steps) != self.max_steps or self.max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {self.max_steps!r}")
        checked["max_steps"] = int(self.max_steps)
        try:
            start = tuple(_check_finite("pursuer_start", v) for v in self.pursuer_start)
        except TypeError:
            start = ()
        if len(start) != 2:
            raise ValueError(
                f"pursuer_start must be a pair (x, y) of finite numbers, got {self.pursuer_start}"
            )
        checked["pursuer_start"] = start
        checked["case"] = int(self.case)
        # Coerce to plain Python numbers so that configuration ints (a Hydra `2`) behave as floats.
        for name, value in checked.items():
            object.__setattr__(self, name, value)

    @property
    def slow_when_turning(self) -> bool:
        """Whether the cars run at ``V cos(u)`` (case 2, eq. (43))."""
        return self.case == 2

    @property
    def turn_distance(self) -> float:
        """``d = L_p / tan(u_p,max)``, eq. (46): the distance at which the case-2 evader turns."""
        return min_turning_radius(self.pursuer_wheelbase, self.pursuer_max_steer)

    @property
    def max_distance_change(self) -> float:
        """``Delta D_max = (V_p + V_e) T``, eq. (36)."""
        return (self.pursuer_speed + self.evader_speed) * self.time_step

    @property
    def duration(self) -> float:
        """The length of a game in seconds, ``max_steps * T``."""
        return round(self.max_steps * self.time_step, 10)

    def max_steer(self, player: str) -> float:
        """The steering limit of ``player`` ("pursuer" or "evader")."""
        _check_player(player)
        return self.pursuer_max_steer if player == "pursuer" else self.evader_max_steer

    def line_of_sight(self, state: GameState) -> tuple[Tensor, Tensor]:
        """The LOS angle from the pursuer to the evader (atan2, eq. (18)) and the distance D, eq. (34)."""
        dx = state.x_e - state.x_p
        dy = state.y_e - state.y_p
        return torch.atan2(dy, dx), torch.hypot(dx, dy)

    def initial_state(self, evader_start: Tensor) -> GameState:
        """Fresh games with the evader at ``evader_start`` ``(*B, 2)`` (m) and the pursuer at its start.

        The dtype and device follow ``evader_start`` (a non-floating input is cast to the default dtype).
        """
        evader_start = torch.as_tensor(evader_start)
        if not evader_start.is_floating_point():
            evader_start = evader_start.to(torch.get_default_dtype())
        # Own storage with standard strides: a state field is never a strided view (compiled code is specialised
        # on strides, and a strided view of an (L, 2) start tensor would not look like the fields of later states).
        x_e = evader_start[..., 0].clone(memory_format=torch.contiguous_format)
        y_e = evader_start[..., 1].clone(memory_format=torch.contiguous_format)
        x_p = torch.full_like(x_e, self.pursuer_start[0])
        y_p = torch.full_like(x_e, self.pursuer_start[1])
        theta_p = torch.full_like(x_e, self.pursuer_heading)
        theta_e = torch.full_like(x_e, self.evader_heading)
        los = torch.atan2(y_e - y_p, x_e - x_p)
        return GameState(
            x_p=x_p,
            y_p=y_p,
            theta_p=theta_p,
            x_e=x_e,
            y_e=y_e,
            theta_e=theta_e,
            delta_p_prev=wrap_angle(los - theta_p),  # so that the first delta_rate is 0
            delta_e_prev=wrap_angle(los - theta_e),
            steps=torch.zeros(x_e.shape, dtype=torch.int64, device=x_e.device),
        )

    def reset(self, state: GameState, mask: Tensor, evader_start: Tensor) -> GameState:
        """Restarts the games where ``mask`` (bool ``(*B)``) is True, with the evader at ``evader_start``
        ``(*B, 2)`` (or broadcastable); the other games are returned unchanged."""
        evader_start = torch.as_tensor(evader_start, dtype=state.x_e.dtype, device=state.x_e.device)
        return select_state(mask, self.initial_state(evader_start), state)

    def observe(self, state: GameState, player: str) -> Tensor:
        """The observation ``[delta, delta_rate, distance, relative_heading]`` ``(*B, 4)`` of ``player``.

        ``delta`` is eq. (18) for that player, ``delta_rate = wrap(delta_t - delta_{t-1}) / T``, ``distance``
        is eq. (34) and ``relative_heading = wrap(theta_other - theta_self)``.
        """
        _check_player(player)
        los, distance = self.line_of_sight(state)
        if player == "pursuer":
            return self._features(los, distance, state.theta_p, state.theta_e, state.delta_p_prev)
        return self._features(los, distance, state.theta_e, state.theta_p, state.delta_e_prev)

    def observe_both(self, state: GameState) -> tuple[Tensor, Tensor]:
        """``(observe(state, "pursuer"), observe(state, "evader"))``, sharing the LOS computation."""
        los, distance = self.line_of_sight(state)
        obs_p = self._features(los, distance, state.theta_p, state.theta_e, state.delta_p_prev)
        obs_e = self._features(los, distance, state.theta_e, state.theta_p, state.delta_e_prev)
        return obs_p, obs_e

    def _features(
        self, los: Tensor, distance: Tensor, theta_self: Tensor, theta_other: Tensor, delta_prev: Tensor
    ) -> Tensor:
        delta = wrap_angle(los - theta_self)  # eq. (18)
        delta_rate = wrap_angle(delta - delta_prev) / self.time_step
        relative_heading = wrap_angle(theta_other - theta_self)
        return torch.stack((delta, delta_rate, distance, relative_heading), dim=-1)

    def step(self, state: GameState, u_p: Tensor, u_e: Tensor) -> StepResult:
        """Plays one tick: clips both steering angles, moves both cars, scores and checks the end.

        Args:
            state: the games at ``t``.
            u_p, u_e: the requested steering angles (rad), broadcastable to ``(*B)``; both must have been
                computed from ``state`` (the cars move simultaneously).

        Returns:
            A :class:`StepResult` with the state at ``t + 1``, the pursuer's reward (eq. (37)), ``terminated``
            (capture, eq. (19)), ``truncated`` (time limit without capture) and the applied steering angles.
            Games that were already over are stepped like the others.
        """
        u_p = torch.clamp(u_p, -self.pursuer_max_steer, self.pursuer_max_steer)  # u in [-u_max, u_max]
        u_e = torch.clamp(u_e, -self.evader_max_steer, self.evader_max_steer)
        los, distance = self.line_of_sight(state)
        slow = self.slow_when_turning
        x_p, y_p, theta_p = car_step(
            state.x_p, state.y_p, state.theta_p, u_p,
            self.pursuer_speed, self.pursuer_wheelbase, self.time_step, slow,
        )  # fmt: skip
        x_e, y_e, theta_e = car_step(
            state.x_e, state.y_e, state.theta_e, u_e,
            self.evader_speed, self.evader_wheelbase, self.time_step, slow,
        )  # fmt: skip
        next_distance = torch.hypot(x_e - x_p, y_e - y_p)  # eq. (34) at t + 1
        reward_p = (distance - next_distance) / self.max_distance_change  # eqs. (35)-(37)
        if self.capture == "swept":
            closest = closest_approach(state.x_e - state.x_p, state.y_e - state.y_p, x_e - x_p, y_e - y_p)
        else:
            closest = next_distance
        terminated = closest < self.capture_radius  # eq. (19)
        steps = state.steps + 1
        truncated = (steps >= self.max_steps) & ~terminated
        next_state = GameState(
            x_p=x_p,
            y_p=y_p,
            theta_p=theta_p,
            x_e=x_e,
            y_e=y_e,
            theta_e=theta_e,
            delta_p_prev=wrap_angle(los - state.theta_p),
            delta_e_prev=wrap_angle(los - state.theta_e),
            steps=steps,
        )
        return StepResult(next_state, reward_p, terminated, truncated, u_p, u_e)


def closest_approach(dx0: Tensor, dy0: Tensor, dx1: Tensor, dy1: Tensor) -> Tensor:
    """The smallest distance between two cars during a step, each moving on the straight line between its
    samples: ``min over s in [0, 1] of |r0 + s (r1 - r0)|`` for the relative positions ``r0 = (dx0, dy0)`` at
    ``t`` and ``r1 = (dx1, dy1)`` at ``t + 1``."""
    ddx, ddy = dx1 - dx0, dy1 - dy0
    moved = ddx * ddx + ddy * ddy
    tiny = torch.finfo(moved.dtype).tiny
    s = (-(dx0 * ddx + dy0 * ddy) / moved.clamp_min(tiny)).clamp(0.0, 1.0)  # 0 when the cars kept their offset
    return torch.hypot(dx0 + s * ddx, dy0 + s * ddy)


def _check_player(player: str) -> None:
    if player not in PLAYERS:
        raise ValueError(f"player must be 'pursuer' or 'evader', got {player!r}")


class BatchedGame:
    """A stateful convenience wrapper: one :class:`PursuitEvasion` and the :class:`GameState` of a batch.

    Args:
        game: the game's parameters and rules.
        starts: the evader starts ``(*B, 2)``; they fix the batch shape, dtype and device.

    Example:
        >>> env = BatchedGame(PursuitEvasion(), torch.tensor([[-6.0, 7.0], [2.0, 4.0]], dtype=torch.float64))
        >>> result = env.step(env.observe("pursuer")[..., 0], env.observe("evader")[..., 0])
        >>> state = env.reset(mask=result.terminated)  # restart the captured games at their starts
    """

    def __init__(self, game: PursuitEvasion, starts: Tensor) -> None:
        self.game = game
        self.state = game.initial_state(starts)
        self.starts = torch.as_tensor(starts).to(self.state.x_e)

    def reset(self, mask: Tensor | None = None, starts: Tensor | None = None) -> GameState:
        """Restarts the games where ``mask`` is True (all games if None), at ``starts`` (default: the starts
        given last). Returns the new state."""
        if starts is not None:
            self.starts = torch.as_tensor(starts, dtype=self.state.x_e.dtype, device=self.state.x_e.device)
        if mask is None:
            self.state = self.game.initial_state(self.starts)
        else:
            self.state = self.game.reset(self.state, mask, self.starts)
        return self.state

    def observe(self, player: str) -> Tensor:
        """The observation ``(*B, 4)`` of ``player``; see :meth:`PursuitEvasion.observe`."""
        return self.game.observe(self.state, player)

    def step(self, u_p: Tensor, u_e: Tensor) -> StepResult:
        """Plays one tick of every game and keeps the new state; see :meth:`PursuitEvasion.step`."""
        result = self.game.step(self.state, u_p, u_e)
        self.state = result.state
        return result
