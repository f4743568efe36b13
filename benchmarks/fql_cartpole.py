"""Fuzzy Q-learning on CartPole-v1: train learners on the batched CartPole, score their greedy controllers.

    python benchmarks/fql_cartpole.py                          # 16 learners x 300 episodes, FQLConfig's defaults
    python benchmarks/fql_cartpole.py --episodes 100 method.policy=vote method.n_mfs=5
    python benchmarks/fql_cartpole.py --seed 16 --learners 32 method.symmetry=q   # game=cartpole's default

Each learner's final greedy controller plays Gymnasium's 100 seeded starts (``reset(seed=10_000 + i)``'s
``env.unwrapped.state``) in the batched CartPole, which steps as Gymnasium's own env does to float64 rounding
(``tests/test_classic.py``); its score is the mean return.  Prints the scores, their median, how many reach 475
(Gymnasium's threshold) and the wall time.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch

from fuzzytorch import rng
from fuzzytorch.agents import FQLAgent, FQLConfig, Transition
from fuzzytorch.games.classic import CartPole
from fuzzytorch.games.protocol import select


def train_cartpole(learners: int, episodes: int, seed: int = 0, ticks: int | None = None,
                   **options) -> tuple[FQLAgent, dict, torch.Tensor]:
    """Trains ``learners`` FQL learners on the batched CartPole for ``episodes`` episodes each (games restarted by
    mask), or for ``ticks`` ticks if that comes first; returns the agent, its final state and each learner's
    episode returns ``(L, episodes)`` (0 for episodes not played)."""
    game = CartPole()
    keys = rng.learner_keys(seed, learners)
    agent = FQLAgent(FQLConfig(**options), learners, keys, episodes, game.observation_space("agent"),
                     game.action_space("agent"))
    episode = torch.ones(learners, dtype=torch.int64)
    state = agent.begin_episode(agent.state(), torch.ones(learners, dtype=torch.bool), episode)
    game_state = game.reset(keys, episode)
    steps = torch.zeros(learners, dtype=torch.int64)
    returns = torch.zeros(learners, episodes + 1, dtype=torch.float64)
    rows = torch.arange(learners)
    tick = 0
    while bool((episode <= episodes).any()) and (ticks is None or tick < ticks):
        obs = game.observe(game_state)["agent"]
        action = agent.act(state, obs, steps)
        result = game.step(game_state, {"agent": action})
        active = episode <= episodes
        state, _ = agent.learn(state, Transition(obs, action, result.applied["agent"], result.reward["agent"],
                                                 game.observe(result.state)["agent"], result.terminated,
                                                 result.truncated, active))
        returns[rows, episode.clamp(max=episodes)] += result.reward["agent"] * active
        done = result.terminated | result.truncated
        episode = episode + done.to(torch.int64)
        game_state = select(done, game.reset(keys, episode), result.state)
        state = agent.begin_episode(state, done, episode)
        steps, tick = steps + 1, tick + 1
    return agent, state, returns[:, 1:]


def gymnasium_starts(episodes: int, first_seed: int = 10_000) -> torch.Tensor:
    """The physical starts ``(episodes, 4)`` of Gymnasium's ``CartPole-v1`` after ``reset(seed=first_seed + i)``."""
    env = gym.make("CartPole-v1")
    starts = []
    for i in range(episodes):
        env.reset(seed=first_seed + i)
        starts.append(np.array(env.unwrapped.state, dtype=np.float64))
    return torch.tensor(np.stack(starts))


def greedy_returns(agent: FQLAgent, state: dict, starts: torch.Tensor) -> torch.Tensor:
    """Each learner's greedy return from each start ``(E, 4)``, all at once: ``(L, E)``."""
    game = CartPole()
    game_state = game.initial_state(starts.expand(agent.learners, -1, -1))
    alive = torch.ones(game_state.steps.shape, dtype=torch.bool)
    returns = torch.zeros(game_state.steps.shape, dtype=torch.float64)
    for _ in range(game.max_steps):
        result = game.step(game_state, {"agent": agent.greedy(state, game.observe(game_state)["agent"])})
        returns += alive * result.reward["agent"]
        alive = alive & ~(result.terminated | result.truncated)
        game_state = result.state
    return returns


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--learners", type=int, default=16)
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("options", nargs="*", help="method.KEY=VALUE overrides of FQLConfig")
    args = parser.parse_args()
    torch.set_num_threads(1)
    options = {}
    for item in args.options:
        key, value = item.removeprefix("method.").split("=", 1)
        kind = type(getattr(FQLConfig(), key))
        options[key] = value if kind is str else kind(float(value)) if kind in (int, float) else float(value)
    start = time.perf_counter()
    agent, state, _ = train_cartpole(args.learners, args.episodes, args.seed, **options)
    scores = greedy_returns(agent, state, gymnasium_starts(100)).mean(1)
    print(f"fql {options or 'defaults'}, {args.learners} learners x {args.episodes} episodes, "
          f"{time.perf_counter() - start:.0f} s")
    print("greedy mean returns over Gymnasium's 100 seeded starts:", [round(s) for s in scores.tolist()])
    print(f"median {scores.median().item():.1f}, >= 475: {int((scores >= 475).sum())} of {args.learners}")


if __name__ == "__main__":
    main()
