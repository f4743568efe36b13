"""A PettingZoo ``ParallelEnv`` of the two-player pursuit-evasion game, in which both players act."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo.utils.env import ParallelEnv

from fuzzytorch.games.envs import SingleGame, render_paths, steering_from_action

PURSUER = "pursuer_0"
EVADER = "evader_0"


class PursuitEvasionParallelEnv(ParallelEnv[str, np.ndarray, np.ndarray]):
    r"""The pursuit-evasion game of two cars (Desouky & Schwartz 2011) with both players learning.

    ## Agents
    ``pursuer_0`` and ``evader_0``; both act at every step, from the same state, and both leave
    ``self.agents`` when the game ends.

    ## Action Spaces
    ``Box(-u_max, u_max, (1,), float32)``, each agent's steering angle (rad): ``u_max`` = 0.5 for the pursuer,
    1.0 for the evader, eq. (15); actions outside are clipped.

    ## Observation Spaces
    ``Box((4,), float32)`` for each agent, its own view:

    | Num | Observation                                  | Min     | Max                      |
    |-----|----------------------------------------------|---------|--------------------------|
    | 0   | LOS error ``delta``, eq. (18), wrapped (rad)  | -pi     | pi                       |
    | 1   | its rate ``wrap(delta_t - delta_{t-1})/T``    | -2 pi/T | 2 pi/T                   |
    | 2   | distance ``D``, eq. (34) (m)                 | 0       | farthest start + (V_p+V_e) 60 s |
    | 3   | ``wrap(theta_other - theta_self)`` (rad)      | -pi     | pi                       |

    ## Rewards
    Zero-sum: the pursuer gets ``(D_t - D_{t+1}) / ((V_p + V_e) T)``, eq. (37); the evader its negative.

    ## Starting State
    The pursuer at (0, 0), both headings 0 (section 6.1); the evader at ``evader_start`` (or
    ``options["evader_start"]``) if given, else uniform in ``[-arena, arena]^2`` outside a disc of
    ``min_start_distance`` around the pursuer, drawn from the generator seeded by ``reset(seed=...)``.

    ## Episode End
    Both agents terminate on capture (distance after a step below 0.1 m, eq. (19)) and are truncated after
    ``max_steps`` (600) steps without capture.

    ## Arguments
    ``PursuitEvasionParallelEnv(case=3, evader_start=None, arena=10.0, min_start_distance=1.0,
    render_mode=None, **game_kwargs)``; ``case`` 1 and 3 are the same game here (eq. (15)); in case 2 the cars
    slow while turning (eqs. (42)-(43)).
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "fuzzytorch_pursuit_evasion_v0",
        "render_modes": ["rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        case: int = 3,
        evader_start: tuple[float, float] | None = None,
        arena: float = 10.0,
        min_start_distance: float = 1.0,
        render_mode: str | None = None,
        **game_kwargs: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.single = SingleGame(case, evader_start, arena, min_start_distance, game_kwargs)
        self.game = self.single.game
        self.render_mode = render_mode
        self.possible_agents = [PURSUER, EVADER]
        self.agents: list[str] = []
        self.observation_spaces = {agent: self.single.observation_space() for agent in self.possible_agents}
        self.action_spaces = {
            PURSUER: self.single.action_space("pursuer"),
            EVADER: self.single.action_space("evader"),
        }
        self._np_random, _ = seeding.np_random()
        self._state = self.single.initial_state(self.single.evader_start or (0.0, 0.0))
        self._trail: list[tuple[float, float, float, float]] = []

    def observation_space(self, agent: str) -> spaces.Box:
        """The same ``Box`` object at every call, as PettingZoo requires."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        """The same ``Box`` object at every call, as PettingZoo requires."""
        return self.action_spaces[agent]

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Starts a new game; ``options={"evader_start": (x, y)}`` overrides the start for this game."""
        if seed is not None:
            self._np_random, _ = seeding.np_random(seed)
        if options is not None and options.get("evader_start") is not None:
            start = self.single.check_reset_start(options["evader_start"])
        else:
            start = self.single.draw_start(self._np_random)
        self._state = self.single.initial_state(start)
        self._trail = [self._positions()]
        self.agents = list(self.possible_agents)
        obs = self.single.observations(self._state)
        info = {"evader_start": start, "distance": self.single.distance(self._state)}
        return {PURSUER: obs["pursuer"], EVADER: obs["evader"]}, {agent: dict(info) for agent in self.agents}

    def step(
        self, actions: dict[str, np.ndarray]
    ) -> tuple[
        dict[str, np.ndarray], dict[str, float], dict[str, bool], dict[str, bool], dict[str, dict[str, Any]]
    ]:
        """Plays one tick with both agents' steering angles."""
        if not self.agents:
            raise RuntimeError("the game is over: call reset() before step()")
        missing = [agent for agent in self.agents if agent not in actions]
        if missing:
            raise ValueError(f"missing action(s) for {missing}; both agents act at every step")
        result = self.single.step(
            self._state, steering_from_action(actions[PURSUER]), steering_from_action(actions[EVADER])
        )
        self._state = result.state
        if self.render_mode is not None:
            self._trail.append(self._positions())
        obs = self.single.observations(self._state)
        reward_p = float(result.reward_p)
        terminated = bool(result.terminated)
        truncated = bool(result.truncated)
        info: dict[str, Any] = {"distance": self.single.distance(self._state)}
        if terminated:
            info["capture_time"] = round(int(result.state.steps) * self.game.time_step, 10)
        infos = {
            PURSUER: {**info, "steering": float(result.u_p_applied)},
            EVADER: {**info, "steering": float(result.u_e_applied)},
        }
        agents = self.agents
        if terminated or truncated:
            self.agents = []
        return (
            {PURSUER: obs["pursuer"], EVADER: obs["evader"]},
            {PURSUER: reward_p, EVADER: -reward_p},
            dict.fromkeys(agents, terminated),
            dict.fromkeys(agents, truncated),
            infos,
        )

    def render(self) -> np.ndarray | None:
        """An RGB frame of both paths so far if ``render_mode == "rgb_array"``, else None."""
        if self.render_mode != "rgb_array":
            return None
        trail = np.asarray(self._trail or [self._positions()], dtype=np.float64)
        return render_paths(trail[:, :2], trail[:, 2:])

    def _positions(self) -> tuple[float, float, float, float]:
        s = self._state
        return float(s.x_p), float(s.y_p), float(s.x_e), float(s.y_e)
