"""A Gymnasium environment for one player of the pursuit-evasion game, the other playing its classical
strategy.

Registered as ``fuzzytorch/PursuitEvasion-v0`` when :mod:`fuzzytorch.games` is imported. The physics is that
of :class:`~fuzzytorch.games.core.PursuitEvasion` (one game, batch shape ``()``, float64); this module adds
only the start drawing, the spaces, the conversion to numpy and a cheap ``rgb_array`` renderer, which the
PettingZoo environment (:mod:`fuzzytorch.games.parallel`) shares.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from fuzzytorch.games.core import PLAYERS, GameState, PursuitEvasion, StepResult
from fuzzytorch.games.strategies import classical_policies

ENV_ID = "fuzzytorch/PursuitEvasion-v0"
GAME_PARAMETERS = tuple(f.name for f in dataclasses.fields(PursuitEvasion) if f.name != "case")
RENDER_SIZE = 400


class SingleGame:
    """One game in float64 with its start distribution and Box spaces; shared by the environment adapters.

    Args:
        case: the game's case (1, 2 or 3).
        evader_start: a fixed evader start ``(x, y)``, or None to draw one at each reset.
        arena: evader starts are drawn uniformly from ``[-arena, arena]^2`` (m) ...
        min_start_distance: ... rejecting those closer than this to the pursuer (m).
        game_kwargs: further :class:`PursuitEvasion` parameters (``max_steps``, ``capture_radius``, ...).
    """

    def __init__(
        self,
        case: int,
        evader_start: tuple[float, float] | None,
        arena: float,
        min_start_distance: float,
        game_kwargs: dict[str, Any],
    ) -> None:
        unknown = sorted(set(game_kwargs) - set(GAME_PARAMETERS))
        if unknown:
            raise ValueError(f"unknown game parameter(s) {unknown}; allowed: {list(GAME_PARAMETERS)}")
        self.game = PursuitEvasion(case=case, **game_kwargs)
        arena = float(arena)
        if not (math.isfinite(arena) and arena > 0.0):
            raise ValueError(f"arena must be a finite number > 0, got {arena}")
        min_start_distance = float(min_start_distance)
        if not (math.isfinite(min_start_distance) and min_start_distance >= 0.0):
            raise ValueError(f"min_start_distance must be a finite number >= 0, got {min_start_distance}")
        px, py = self.game.pursuer_start
        farthest = max(math.hypot(cx - px, cy - py) for cx in (-arena, arena) for cy in (-arena, arena))
        if farthest <= min_start_distance:
            raise ValueError(
                f"min_start_distance={min_start_distance} leaves no start in the arena [-{arena}, {arena}]^2"
            )
        self.arena = arena
        self.min_start_distance = min_start_distance
        self.evader_start = None if evader_start is None else self.check_apart(self.check_start(evader_start))
        self.classical_pursuer, self.classical_evader = classical_policies(self.game)

        if self.evader_start is not None:
            farthest = max(farthest, math.hypot(self.evader_start[0] - px, self.evader_start[1] - py))
        travel = (self.game.pursuer_speed + self.game.evader_speed) * self.game.duration
        rate = 2.0 * math.pi / self.game.time_step
        self.max_start_distance = farthest  # starts the observation space covers for a whole game
        self.max_distance = farthest + travel
        largest = float(np.finfo(np.float32).max)
        if not self.max_distance < largest:
            raise ValueError(
                f"pursuer_speed={self.game.pursuer_speed:g} and evader_speed={self.game.evader_speed:g} m/s over "
                f"{self.game.duration:g} s give distances up to {self.max_distance:.3g} m, more than a float32 "
                f"observation holds ({largest:.3g}); give speeds whose distances it can hold"
            )
        if not rate < largest:
            raise ValueError(f"time_step={self.game.time_step:g} gives |δ̇| up to 2π/T = {rate:.3g} rad/s, more than "
                             f"a float32 observation holds ({largest:.3g})")
        self.observation_low = np.array([-math.pi, -rate, 0.0, -math.pi], dtype=np.float32)
        self.observation_high = np.array([math.pi, rate, self.max_distance, math.pi], dtype=np.float32)

    @staticmethod
    def check_start(start: Any) -> tuple[float, float]:
        """A start as a pair of finite floats, or a ValueError."""
        values = np.asarray(start, dtype=np.float64).reshape(-1)
        if values.shape != (2,) or not np.all(np.isfinite(values)):
            raise ValueError(f"evader_start must be a pair (x, y) of finite numbers, got {start!r}")
        return float(values[0]), float(values[1])

    def check_reset_start(self, start: Any) -> tuple[float, float]:
        """A start given to ``reset``: a finite pair (:meth:`check_start`), outside the capture radius
        (:meth:`check_apart`), covered by the observation space (:meth:`check_covered`)."""
        return self.check_covered(self.check_apart(self.check_start(start)))

    def check_apart(self, start: tuple[float, float]) -> tuple[float, float]:
        """``start``, or a ValueError if it lies within the capture radius of the pursuer's start: such a game
        ends before it begins."""
        px, py = self.game.pursuer_start
        distance = math.hypot(start[0] - px, start[1] - py)
        if distance <= self.game.capture_radius:
            raise ValueError(
                f"evader_start {start} is {distance:.4g} m from the pursuer's start ({px:g}, {py:g}), within the "
                f"capture radius ({self.game.capture_radius:g} m): the game would end before it begins"
            )
        return start

    def check_covered(self, start: tuple[float, float]) -> tuple[float, float]:
        """``start``, or a ValueError if it lies farther from the pursuer than the observation space covers (its
        distance would be clipped)."""
        px, py = self.game.pursuer_start
        distance = math.hypot(start[0] - px, start[1] - py)
        if distance > self.max_start_distance:
            raise ValueError(
                f"evader_start {start} is {distance:.4g} m from the pursuer, farther than this env's observation "
                f"space covers ({self.max_start_distance:.4g} m: the arena's corners or the evader_start it was made "
                f"with); make the env with evader_start={start} or a larger arena"
            )
        return start

    def distance(self, state: GameState) -> float:
        """The distance between the cars, eq. (34) (m), as it is: not clipped to the observation space."""
        return float(self.game.observe_both(state)[0][2])

    def observation_space(self) -> spaces.Box:
        """``Box`` of ``[delta, delta_rate, distance, relative_heading]``, see :class:`PursuitEvasion`."""
        return spaces.Box(self.observation_low, self.observation_high, dtype=np.float32)

    def action_space(self, player: str) -> spaces.Box:
        """``Box(-u_max, u_max, (1,))`` for ``player``."""
        limit = np.float32(self.game.max_steer(player))
        return spaces.Box(-limit, limit, shape=(1,), dtype=np.float32)

    def draw_start(self, rng: np.random.Generator) -> tuple[float, float]:
        """The fixed start, or one drawn uniformly from the arena outside the disc around the pursuer."""
        if self.evader_start is not None:
            return self.evader_start
        px, py = self.game.pursuer_start
        while True:  # rejection sampling; the disc covers a small part of the arena
            x, y = rng.uniform(-self.arena, self.arena, size=2)
            if math.hypot(x - px, y - py) > self.min_start_distance:
                return float(x), float(y)

    def initial_state(self, start: tuple[float, float]) -> GameState:
        """A fresh game, batch shape ``()``, float64."""
        return self.game.initial_state(torch.tensor(start, dtype=torch.float64))

    def observations(self, state: GameState) -> dict[str, np.ndarray]:
        """Both players' observations as new float32 arrays, clipped to the observation bounds."""
        obs_p, obs_e = self.game.observe_both(state)
        return {
            "pursuer": np.clip(obs_p.numpy().astype(np.float32), self.observation_low, self.observation_high),
            "evader": np.clip(obs_e.numpy().astype(np.float32), self.observation_low, self.observation_high),
        }

    def step(self, state: GameState, u_p: float | None, u_e: float | None) -> StepResult:
        """One tick; a player whose steering is None plays its classical strategy."""
        obs_p, obs_e = self.game.observe_both(state)
        steer_p = self.classical_pursuer(obs_p) if u_p is None else torch.tensor(u_p, dtype=torch.float64)
        steer_e = self.classical_evader(obs_e) if u_e is None else torch.tensor(u_e, dtype=torch.float64)
        return self.game.step(state, steer_p, steer_e)


def steering_from_action(action: Any) -> float:
    """The steering angle in a ``(1,)`` action, as a float; a ValueError for anything else."""
    values = np.asarray(action, dtype=np.float64).reshape(-1)
    if values.shape != (1,) or not np.isfinite(values[0]):
        raise ValueError(f"an action must hold one finite steering angle, got {action!r}")
    return float(values[0])


def render_paths(pursuer: np.ndarray, evader: np.ndarray, size: int = RENDER_SIZE) -> np.ndarray:
    """An RGB image ``(size, size, 3)`` of the two paths ``(n, 2)``: pursuer red, evader blue, the current
    positions as larger squares. The view fits both paths, with at least 4 m across."""
    points = np.concatenate((pursuer, evader))
    low, high = points.min(axis=0), points.max(axis=0)
    centre = (low + high) / 2.0
    half_span = max(float((high - low).max()) / 2.0 + 1.0, 2.0)
    scale = (size - 1) / (2.0 * half_span)
    frame = np.full((size, size, 3), 255, dtype=np.uint8)

    def stamp(xy: np.ndarray, radius: int, colour: tuple[int, int, int]) -> None:
        cols = np.rint((xy[:, 0] - centre[0]) * scale + (size - 1) / 2.0).astype(np.int64)
        rows = np.rint((centre[1] - xy[:, 1]) * scale + (size - 1) / 2.0).astype(np.int64)
        offsets = np.arange(-radius, radius + 1)
        r = (rows[:, None, None] + offsets[None, :, None]).repeat(len(offsets), axis=2).ravel()
        c = (cols[:, None, None] + offsets[None, None, :]).repeat(len(offsets), axis=1).ravel()
        frame[np.clip(r, 0, size - 1), np.clip(c, 0, size - 1)] = colour

    stamp(pursuer, 1, (220, 40, 40))
    stamp(evader, 1, (40, 70, 220))
    stamp(pursuer[-1:], 4, (150, 0, 0))
    stamp(evader[-1:], 4, (0, 20, 140))
    return frame


class PursuitEvasionEnv(gym.Env[np.ndarray, np.ndarray]):
    r"""One player of the pursuit-evasion game of two cars (Desouky & Schwartz 2011); the other player plays
    its classical strategy.

    ## Description
    A pursuer (2 m/s, steering within 0.5 rad) chases a slower, more manoeuvrable evader (1 m/s, 1 rad). Both
    are cars, eq. (15); in case 2 they slow to ``V cos(u)`` while turning, eqs. (42)-(43). The learner is
    ``player``; the opponent plays the classical pursuer, eqs. (17)-(18), or the classical evader: run along
    the line of sight (cases 1 and 3), or eqs. (44)-(46) (case 2: turn away once closer than ``d = L_p /
    tan(u_p,max)``). Both steering angles are computed from the same state.

    ## Action Space
    ``Box(-u_max, u_max, (1,), float32)``: the learner's steering angle (rad); ``u_max`` is 0.5 for the
    pursuer and 1.0 for the evader. Actions outside it are clipped, eq. (15).

    ## Observation Space
    ``Box((4,), float32)``, the learner's view:

    | Num | Observation                                  | Min     | Max                      |
    |-----|----------------------------------------------|---------|--------------------------|
    | 0   | LOS error ``delta``, eq. (18), wrapped (rad)  | -pi     | pi                       |
    | 1   | its rate ``wrap(delta_t - delta_{t-1})/T``    | -2 pi/T | 2 pi/T                   |
    | 2   | distance ``D``, eq. (34) (m)                 | 0       | farthest start + (V_p+V_e) 60 s |
    | 3   | ``wrap(theta_other - theta_self)`` (rad)      | -pi     | pi                       |

    The LOS angle is that from the pursuer to the evader for both players; the rate is 0 at the first step.

    ## Rewards
    The pursuer gets ``(D_t - D_{t+1}) / ((V_p + V_e) T)`` each step, eq. (37), in ``[-1, 1]``; the evader
    gets its negative.

    ## Starting State
    The pursuer at (0, 0), both headings 0 (section 6.1). The evader at ``evader_start`` (or at
    ``options["evader_start"]`` of ``reset``) if given, else uniform in ``[-arena, arena]^2`` (default 10 m)
    outside a disc of ``min_start_distance`` (default 1 m) around the pursuer, drawn with ``self.np_random``.

    ## Episode End
    Terminated on capture, the distance after a step below 0.1 m, eq. (19) (``info["capture_time"]`` then
    holds steps x T in seconds). Truncated after ``max_steps`` steps (600, i.e. 60 s) without capture. A step
    after either raises ``gymnasium.error.ResetNeeded``. ``info["distance"]`` is the true distance, never clipped;
    a start passed to ``reset`` farther than the observation space covers raises a ValueError.

    ## Arguments
    ``gymnasium.make("fuzzytorch/PursuitEvasion-v0", case=1, player="pursuer", evader_start=None, arena=10.0,
    min_start_distance=1.0, render_mode=None, **game_kwargs)``, where ``game_kwargs`` are further
    :class:`PursuitEvasion` parameters (``max_steps``, ``capture_radius``, ``evader_speed``, ...).
    ``render_mode="rgb_array"`` draws both paths.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        case: int = 1,
        player: str = "pursuer",
        evader_start: tuple[float, float] | None = None,
        arena: float = 10.0,
        min_start_distance: float = 1.0,
        render_mode: str | None = None,
        **game_kwargs: Any,
    ) -> None:
        if player not in PLAYERS:
            raise ValueError(f"player must be 'pursuer' or 'evader', got {player!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.single = SingleGame(case, evader_start, arena, min_start_distance, game_kwargs)
        self.game = self.single.game
        self.player = player
        self.render_mode = render_mode
        self.observation_space = self.single.observation_space()
        self.action_space = self.single.action_space(player)
        self._state = self.single.initial_state(self.single.evader_start or (0.0, 0.0))
        self._trail: list[tuple[float, float, float, float]] = []
        self._needs_reset = True  # before the first reset and after the game ended

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Starts a new game; ``options={"evader_start": (x, y)}`` overrides the start for this game."""
        super().reset(seed=seed)
        if options is not None and options.get("evader_start") is not None:
            start = self.single.check_reset_start(options["evader_start"])
        else:
            start = self.single.draw_start(self.np_random)
        self._state = self.single.initial_state(start)
        self._trail = [self._positions()]
        self._needs_reset = False
        obs = self.single.observations(self._state)[self.player]
        return obs, {"evader_start": start, "distance": self.single.distance(self._state)}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Plays one tick with the learner's steering ``action`` and the opponent's classical steering.

        Raises ``gymnasium.error.ResetNeeded`` once the game has ended (terminated or truncated), or before the first
        :meth:`reset`: a finished game does not go on.
        """
        if self._needs_reset:
            raise gym.error.ResetNeeded("the game has ended (terminated or truncated), or was never started: call "
                                        "reset() before step()")
        steer = steering_from_action(action)
        if self.player == "pursuer":
            result = self.single.step(self._state, steer, None)
            reward = float(result.reward_p)
            own, other = result.u_p_applied, result.u_e_applied
        else:
            result = self.single.step(self._state, None, steer)
            reward = -float(result.reward_p)
            own, other = result.u_e_applied, result.u_p_applied
        self._state = result.state
        if self.render_mode is not None:
            self._trail.append(self._positions())
        obs = self.single.observations(self._state)[self.player]
        terminated = bool(result.terminated)
        self._needs_reset = terminated or bool(result.truncated)
        info: dict[str, Any] = {
            "distance": self.single.distance(self._state),
            "steering": float(own),
            "opponent_steering": float(other),
        }
        if terminated:
            info["capture_time"] = round(int(result.state.steps) * self.game.time_step, 10)
        return obs, reward, terminated, bool(result.truncated), info

    def render(self) -> np.ndarray | None:
        """An RGB frame of both paths so far if ``render_mode == "rgb_array"``, else None."""
        if self.render_mode != "rgb_array":
            return None
        trail = np.asarray(self._trail or [self._positions()], dtype=np.float64)
        return render_paths(trail[:, :2], trail[:, 2:])

    def _positions(self) -> tuple[float, float, float, float]:
        s = self._state
        return float(s.x_p), float(s.y_p), float(s.x_e), float(s.y_e)
