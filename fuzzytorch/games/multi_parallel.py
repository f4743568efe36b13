"""A PettingZoo ``ParallelEnv`` of the multi-pursuer game (:mod:`fuzzytorch.games.multi_pursuer`), every player
acting: one game of :class:`~fuzzytorch.games.multi_pursuer.MultiPursuerGame` (a batch of one), float64 inside."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
import torch
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv

from fuzzytorch import rng
from fuzzytorch.games.multi_pursuer import EVADER, MATLAB_PURSUERS, MultiPursuerGame


class MultiPursuerParallelEnv(ParallelEnv[str, np.ndarray, np.ndarray]):
    r"""``pursuers`` pursuers against one faster evader (Awheda & Schwartz 2016).

    ## Agents
    ``pursuer_0 … pursuer_{n-1}`` and ``evader``; all act at every step, from the same state, and all leave
    ``self.agents`` when the game ends.

    ## Action Spaces
    ``Box(-pi, pi, (1,), float32)``: each player's heading (rad; a pursuer's relative to its line of sight to the
    evader with ``frame="line_of_sight"``); another value is wrapped into ``[-pi, pi)``.

    ## Observation Spaces
    ``Box((3,), float32)``: a pursuer sees ``(dx, dy, evader_heading)``, the evader's position relative to its own
    and the evader's heading; the evader ``(dx, dy, heading)``, its position relative to the nearest pursuer and
    its own heading.  ``|dx|, |dy|`` are bounded by the farthest start plus ``(v_p + v_e) T max_steps``.  With
    ``frame="line_of_sight"`` a pursuer sees ``Box((2,), float32)`` ``(distance, beta)``, its distance to the evader
    and ``beta = LOS(E->P) - evader_heading``.

    ## Rewards
    A pursuer: ``2 exp(-dtheta^2) - 1`` where it can capture (``dtheta``: its heading's error from the intercept
    heading), else minus the relative speed; the evader: minus the pursuers' mean.

    ## Starting State
    ``start="ring"``: the evader at the origin with a uniform heading, pursuer ``i`` at the angle ``(i + 1/2) 2 pi/n``
    at a uniform distance in ``ring``, drawn from ``reset(seed=...)`` (each reset after it draws the next game);
    ``start="matlab"``: three pursuers at (-5, 5), (10, 10), (0, -5), the evader heading 0.4 rad.

    ## Episode End
    Every agent terminates on capture (a pursuer within ``capture_radius``) and is truncated when no pursuer can
    capture any more (``infos[agent]["escaped"]``) or after ``max_steps`` (200) steps.

    ## Arguments
    ``MultiPursuerParallelEnv(pursuers=3, start="ring", **game_kwargs)``: the fields of
    :class:`~fuzzytorch.games.multi_pursuer.MultiPursuerGame`.
    """

    metadata: ClassVar[dict[str, Any]] = {"name": "fuzzytorch_multi_pursuer_v0", "render_modes": [],
                                          "is_parallelizable": True}

    def __init__(self, pursuers: int = 3, start: str = "ring", **game_kwargs: Any) -> None:
        self.game = MultiPursuerGame(pursuers, start, **game_kwargs)
        g = self.game
        self.possible_agents = list(g.roles)
        self.agents: list[str] = []
        farthest = max(g.ring[1], *(math.hypot(x, y) for x, y in MATLAB_PURSUERS)) if start == "matlab" else g.ring[1]
        bound = np.float32(farthest + (g.pursuer_speed + g.evader_speed) * g.time_step * g.max_steps)
        low = np.array([-bound, -bound, -np.pi], dtype=np.float32)
        boxes = {EVADER: spaces.Box(low, -low, dtype=np.float32)}
        if g.frame == "line_of_sight":  # (distance, beta)
            pursuer = spaces.Box(np.array([0.0, -np.pi], np.float32), np.array([2 * bound, np.pi], np.float32),
                                 dtype=np.float32)
        else:
            pursuer = spaces.Box(low, -low, dtype=np.float32)
        self.observation_spaces = {a: boxes.get(a, pursuer) for a in self.possible_agents}
        self.action_spaces = {a: spaces.Box(-np.pi, np.pi, (1,), np.float32) for a in self.possible_agents}
        self._keys = rng.learner_keys(int(np.random.SeedSequence().generate_state(1)[0] >> 1), 1)
        self._episode = -1
        self._state = g.reset(self._keys, torch.zeros(1, dtype=torch.int64))

    def observation_space(self, agent: str) -> spaces.Box:
        """The same ``Box`` object at every call, as PettingZoo requires."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        """The same ``Box`` object at every call, as PettingZoo requires."""
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Starts the next game (with ``seed``: the first game of that seed)."""
        if seed is not None:
            self._keys, self._episode = rng.learner_keys(seed, 1), -1
        self._episode += 1
        self._state = self.game.reset(self._keys, torch.full((1,), self._episode, dtype=torch.int64))
        self.agents = list(self.possible_agents)
        return self._observations(), {agent: {} for agent in self.agents}

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], dict[str, float],
                                                            dict[str, bool], dict[str, bool], dict[str, dict]]:
        """Plays one step with every agent's heading."""
        if not self.agents:
            raise RuntimeError("the game is over: call reset() before step()")
        missing = [agent for agent in self.agents if agent not in actions]
        if missing:
            raise ValueError(f"missing action(s) for {missing}; every agent acts at every step")
        heading = {a: torch.tensor([float(np.asarray(actions[a]).reshape(-1)[0])], dtype=self.game.dtype)
                   for a in self.agents}
        result = self.game.step(self._state, heading)
        self._state = result.state
        terminated, truncated = bool(result.terminated[0]), bool(result.truncated[0])
        info = {"captured": terminated, "escaped": truncated and bool(self.game.escaped(result.state)[0]),
                "steps": int(result.state.steps[0])}
        agents = self.agents
        if terminated or truncated:
            self.agents = []
        return (self._observations(), {a: float(result.reward[a][0]) for a in agents},
                dict.fromkeys(agents, terminated), dict.fromkeys(agents, truncated), {a: dict(info) for a in agents})

    def _observations(self) -> dict[str, np.ndarray]:
        obs = self.game.observe(self._state)
        return {a: np.clip(obs[a][0].numpy().astype(np.float32), self.observation_spaces[a].low,
                           self.observation_spaces[a].high) for a in self.possible_agents}
