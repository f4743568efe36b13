"""Greedy evaluation during training: how the trainer scores each learner's controller to keep its best one.

A *scoring* turns a role's greedy policy (every learner's at once, ``obs (L, *, n) -> action (L, *)``) into one score
per learner, lower is better, and the per-start values behind it for the records.  Two are given:

- :class:`CaptureScoring`, the two-car game's: the mean capture time against the classical opponent from fixed
  evader starts (a game without capture counts as twice the time limit);
- :class:`ReturnScoring`, any game of the protocol: minus the mean greedy return over a few fixed starts, played in
  the game itself.

Both play learners × starts as one batch through :attr:`games` (:class:`~fuzzytorch.training.greedy.GreedyGames`:
compiled on padded lanes when the trainer's engine is, else eagerly), the one greedy game of the package.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
import torch
from torch import Tensor

from fuzzytorch import rng
from fuzzytorch.games import classical_policies
from fuzzytorch.games.evaluation import to_seconds
from fuzzytorch.training.greedy import GreedyGames

Policy = Callable[[Tensor], Tensor]

# The seed of the keys of ReturnScoring's starts: the same starts for every learner and run, none of them a
# training start of a run with a small seed (those use seeds seed, seed + 1, …).
EVALUATION_SEED = 1 << 30


def training_starts(grid: int, extent: float) -> list[list[float]]:
    """Centres of a ``grid × grid`` grid over ``[-extent, extent]²`` (64 starts by default, §6)."""
    spacing = 2 * extent / grid
    coords = [-extent + spacing * (i + 0.5) for i in range(grid)]
    return [[x, y] for x in coords for y in coords]


def default_select_positions(grid: int, extent: float) -> list[list[float]]:
    """16 training starts for choosing each learner's best controller: the corners and centre rows of the grid
    (with the default grid, x and y in {±1.25, ±8.75}: near, side-on and far starts in every direction)."""
    starts = training_starts(grid, extent)
    if grid < 4:
        return starts
    picks = sorted({0, grid // 2 - 1, grid // 2, grid - 1})
    return [starts[i * grid + j] for i in picks for j in picks]


def selection_scores(game, times: list[list[float | None]], role: str) -> np.ndarray:
    """Each learner's score ``(L,)`` from its capture times ``[L][S]`` against the classical opponent on the
    selection starts: the mean capture time (lower is better for the pursuer; the evader's score is its negative),
    a game without capture counting as twice the time limit."""
    limit = 2 * game.max_steps * game.time_step
    values = np.array([[limit if t is None else t for t in row] for row in times]).mean(1)
    return values if role == "pursuer" else -values


class CaptureScoring:
    """The two-car game's scoring: capture times from ``positions`` against the classical opponent.

    Args:
        game: the two-car game (:class:`~fuzzytorch.games.two_cars.TwoCarGame`).
        positions: the selection starts of the evader ``[[x, y], …]``.
        learners, dtype, device: of the batch.

    Attributes:
        games: what plays the games (eager until the trainer gives its compiled one).
    """

    def __init__(self, game, positions: list[list[float]], learners: int, dtype: torch.dtype,
                 device: torch.device) -> None:
        self.game, self.rules, self.positions = game, game.rules, positions
        self.learners, self.dtype, self.device = learners, dtype, device
        self.classical = dict(zip(("pursuer", "evader"), classical_policies(self.rules), strict=True))
        self.games = GreedyGames(learners)

    def evaluate(self, role_policies: Mapping[str, Policy], positions: list[list[float]]) -> list[list[float | None]]:
        """Capture times ``[L][S]`` with the given learned policies (the other roles classical) from ``positions``:
        seconds, an exact multiple of ``T`` rounded to 10 decimals, or None where the evader was not caught."""
        players = {**self.classical, **role_policies}
        starts = self.rules.initial_state(torch.tensor(positions, dtype=self.dtype, device=self.device))
        played = self.games.play(self.game, starts, players, self.rules.max_steps)
        return to_seconds(played.capture_step.tolist(), self.rules.time_step)

    def score(self, role: str, policy: Policy) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Scores ``(L,)`` (lower is better) and ``{"<role>_times": (L, S)}`` (NaN: no capture)."""
        times = self.evaluate({role: policy}, self.positions)
        return selection_scores(self.rules, times, role), {f"{role}_times": np.array(times, dtype=float)}


class ReturnScoring:
    """Any game's scoring: minus the mean return of ``role``'s greedy policy over ``starts`` fixed starts.

    The starts are the game's own (``game.reset``) with keys of :data:`EVALUATION_SEED`, the same for every learner;
    the ``L × S`` games play as one batch until each has ended (at most ``max_steps`` ticks), the roles that do not
    learn by their ``strategies``.

    Args:
        game: any game of the protocol.
        learners: ``L``.
        starts: ``S``.
        strategies: ``{role: policy}`` for the roles that do not learn.
        max_steps: an upper bound on an episode's length (a game that has not ended by then is cut there).

    Attributes:
        games: what plays the games (eager until the trainer gives its compiled one).
    """

    def __init__(self, game, learners: int, starts: int, strategies: Mapping[str, Policy], max_steps: int,
                 device: torch.device | str = "cpu") -> None:
        self.game, self.learners, self.starts = game, learners, starts
        self.strategies, self.max_steps = dict(strategies), max_steps
        self.keys = rng.learner_keys(EVALUATION_SEED, starts).to(device)
        self.games = GreedyGames(learners)

    @torch.no_grad()
    def returns(self, policies: Mapping[str, Policy]) -> dict[str, np.ndarray]:
        """The return ``(L, S)`` of every role from every start, with ``policies`` (``obs (L, S, n) -> (L, S)``) for
        the learning roles and the strategies for the others."""
        starts = self.game.reset(self.keys, torch.zeros_like(self.keys))
        played = self.games.play(self.game, starts, {**self.strategies, **policies}, self.max_steps)
        return {role: total.cpu().numpy().astype(float) for role, total in played.returns.items()}

    def score(self, role: str, policy: Policy) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Scores ``(L,)``: minus the mean return; and ``{"<role>_returns": (L, S)}``."""
        returns = self.returns({role: policy})[role]
        return -returns.mean(1), {f"{role}_returns": returns}


# Gymnasium's own envs score the final controllers: episode i of every learner starts from reset(seed=FINAL_SEED + i)
FINAL_SEED = 10_000


def gymnasium_returns(env_id: str, policy: Policy, learners: int, episodes: int, seed: int = FINAL_SEED,
                      dtype: torch.dtype = torch.float64, max_steps: int | None = None) -> np.ndarray:
    """The return ``(L, episodes)`` of ``policy`` (every learner's greedy policy, ``obs (L, E, n) -> (L, E)``) in
    Gymnasium's own env ``gymnasium.make(env_id)``: episode ``i`` of each learner from ``reset(seed=seed + i)``,
    all ``L × E`` episodes in lockstep (a continuous action is clipped to the action space, as the torch games do).
    """
    import gymnasium

    limit = {} if max_steps is None else {"max_episode_steps": max_steps}
    envs = [gymnasium.make(env_id, **limit) for _ in range(learners * episodes)]
    obs = np.stack([env.reset(seed=seed + j % episodes)[0] for j, env in enumerate(envs)]).astype(float)
    space = envs[0].action_space
    discrete = isinstance(space, gymnasium.spaces.Discrete)
    totals, done = np.zeros(len(envs)), np.zeros(len(envs), dtype=bool)
    while not done.all():
        with torch.no_grad():
            actions = policy(torch.as_tensor(obs, dtype=dtype).reshape(learners, episodes, -1))
        actions = actions.reshape(len(envs), -1).cpu().numpy()
        for j in np.flatnonzero(~done):
            if discrete:
                action = int(actions[j, 0])
            else:
                action = np.clip(actions[j], space.low, space.high).astype(space.dtype)
            o, reward, terminated, truncated, _ = envs[j].step(action)
            obs[j], totals[j], done[j] = o, totals[j] + float(reward), terminated or truncated
    for env in envs:
        env.close()
    return totals.reshape(learners, episodes)


class GymnasiumScoring:
    """The scoring of a game that is a Gymnasium env (``game=gymnasium``): minus the mean greedy return over
    ``episodes`` episodes of Gymnasium's env from fixed seeds (:data:`EVALUATION_SEED` + i)."""

    def __init__(self, env_id: str, learners: int, episodes: int, dtype: torch.dtype,
                 max_steps: int | None = None) -> None:
        self.env_id, self.learners, self.episodes, self.dtype, self.max_steps = (env_id, learners, episodes, dtype,
                                                                                 max_steps)

    def score(self, role: str, policy: Policy) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        returns = gymnasium_returns(self.env_id, policy, self.learners, self.episodes, EVALUATION_SEED, self.dtype,
                                    self.max_steps)
        return -returns.mean(1), {f"{role}_returns": returns}
