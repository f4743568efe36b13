"""``method=ppo`` and ``method=sac``: Stable-Baselines3 on the Gymnasium env, one model per learner, written the way
:func:`fuzzytorch.training.run` writes a run.

Read it top to bottom: :func:`run_sb3` builds the run's :class:`~fuzzytorch.training.Trainer` (not to train: it
holds the training starts, the per-episode records, the best controllers, the evaluation and the checkpoints), then
trains learner ``k`` = one SB3 model with seed ``seed + k`` on ``PursuitEvasionEnv`` against the classical opponent:

- **the same training starts**: episode ``i`` of learner ``k`` starts the evader where the trainer's learner ``k``
  would (its counter-based draw from the 64 training starts, :class:`TrainingStarts`);
- **the same budget**: training stops when the learner has played ``train.episodes`` episodes;
- **the same selection**: every ``eval.every`` episodes the greedy policy (SB3's ``deterministic=True``, as
  :class:`~fuzzytorch.agents.sb3.NetworkPolicyAgent`) plays the selection starts against the classical opponent,
  scored as the trainer scores (:func:`~fuzzytorch.training.loop.selection_scores`); the best is kept;
- **the same outputs**: ``results.json`` (:func:`~fuzzytorch.training.run.build_results`), ``last.pt`` and
  ``best.pt`` (the policies as the agent's state, loadable by ``load_trainer``), TensorBoard's charts, the summary
  table; and each final SB3 model as ``sb3/learner_<k>.zip``.

``learning_time_s`` is the wall time inside SB3's ``learn`` less the selection games; ``steps`` counts environment
steps over all learners.  One role learns (SB3 trains a single agent): ``game.learners`` must be ``pursuer`` or
``evader``.  A run cannot be paused and resumed (``train.stop_after``, ``resume``): SB3's optimiser state and SAC's
replay buffer are not in our checkpoints.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger
from torch import nn

from fuzzytorch._io import write_text, write_with
from fuzzytorch.agents.sb3 import check_sb3_run
from fuzzytorch.games import capture_times, classical_policies
from fuzzytorch.games.envs import GAME_PARAMETERS, PursuitEvasionEnv
from fuzzytorch.training.checkpoint import checkpoint_payload, save_checkpoint
from fuzzytorch.training.config import Config, to_config
from fuzzytorch.training.loop import Trainer, selection_scores
from fuzzytorch.training.results import build_results, summary_table
from fuzzytorch.training.tensorboard import TensorBoardLogger

log = logging.getLogger("fuzzytorch")

ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}


class TrainingStarts(gym.Wrapper):
    """Starts episode ``i`` (0-based) of the wrapped env with the evader at ``starts[i]``."""

    def __init__(self, env: gym.Env, starts: list[tuple[float, float]]) -> None:
        super().__init__(env)
        self.starts = starts
        self.episodes = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        start = self.starts[self.episodes]
        self.episodes += 1
        return self.env.reset(seed=seed, options={**(options or {}), "evader_start": start})


def policy_layers(model: BaseAlgorithm) -> list[nn.Linear]:
    """The linear layers, input first, of the network behind an SB3 model's deterministic action."""
    if isinstance(model, SAC):
        return [*(m for m in model.actor.latent_pi if isinstance(m, nn.Linear)), model.actor.mu]
    return [*(m for m in model.policy.mlp_extractor.policy_net if isinstance(m, nn.Linear)), model.policy.action_net]


def learner_starts(trainer: Trainer) -> list[list[tuple[float, float]]]:
    """``[L][E + 1]``: the evader start of each learner's episodes 1 … E + 1, the trainer's draws (SB3 resets once
    more when the budget ends)."""
    episodes = torch.arange(1, trainer.E + 2, device=trainer.device).view(-1, 1).expand(-1, trainer.L)
    starts = trainer._starts_for(episodes).cpu()  # (E + 1, L, 2)
    return [[(float(x), float(y)) for x, y in starts[:, k].tolist()] for k in range(trainer.L)]


def make_env(cfg: Config, role: str, starts: list[tuple[float, float]]) -> gym.Env:
    """``PursuitEvasionEnv`` of the run's game for ``role``, the evader starting at ``starts`` in turn."""
    game = {k: v for k, v in dataclasses.asdict(cfg.game).items() if k in GAME_PARAMETERS}
    return TrainingStarts(PursuitEvasionEnv(case=cfg.game.case, player=role, **game), starts)


class Bookkeeping(BaseCallback):
    """Inside SB3's ``learn``: records learner ``k``'s episodes into the trainer, runs the periodic selection, and
    stops training at the episode budget."""

    def __init__(self, trainer: Trainer, role: str, k: int, rounds: dict[int, dict[str, np.ndarray]]) -> None:
        super().__init__()
        self.trainer, self.role, self.k, self.rounds = trainer, role, k, rounds
        self.episode = 1  # the episode being played, 1-based
        self.length, self.episode_return = 0, 0.0
        self.eval_seconds = 0.0
        self.started = time.perf_counter()

    def _on_step(self) -> bool:
        for done, reward, info in zip(self.locals["dones"], self.locals["rewards"], self.locals["infos"],
                                      strict=True):
            self.length += 1
            self.episode_return += float(reward)
            if done:
                self._end_episode(captured="capture_time" in info)
        return self.episode <= self.trainer.E

    def _end_episode(self, captured: bool) -> None:
        t, k, col = self.trainer, self.k, self.episode - 1
        t.lengths[k, col] = self.length
        t.capture_step[k, col] = self.length if captured else -1
        t.returns[k, col] = self.episode_return
        every = t.cfg.eval.every
        if every > 0 and self.episode % every == 0:
            start = time.perf_counter()
            self._select()
            self.eval_seconds += time.perf_counter() - start
        self.episode += 1
        self.length, self.episode_return = 0, 0.0

    def _select(self) -> None:
        """The greedy policy now against the best so far, on the selection starts (the trainer's rule)."""
        t, role, k = self.trainer, self.role, self.k
        learning_time = time.perf_counter() - self.started - self.eval_seconds  # this learner's, so far
        agent = t.agents[role]
        agent.set_learner(k, policy_layers(self.model))
        mine = {name: value[k:k + 1] for name, value in agent.controller().items()}
        rules, positions = t.game.rules, t.scoring.positions
        policies = dict(zip(("pursuer", "evader"), classical_policies(rules), strict=True))
        policies[role] = agent.policy(mine)
        times = capture_times(rules, policies["pursuer"], policies["evader"],
                              torch.tensor(positions, dtype=t.dtype, device=t.device), learners=1)
        score = selection_scores(rules, times, role)[0]
        S = len(positions)
        record = self.rounds.setdefault(self.episode, {  # as the trainer's evaluation rounds (eval_history)
            "scores": np.full(t.L, np.nan), "times": np.full((t.L, S), np.nan), "steps": np.full(t.L, -1.0),
            "learning_time_s": np.full(t.L, np.nan)})
        record["scores"][k] = score
        record["times"][k] = np.array(times[0], dtype=float)
        record["steps"][k] = self.model.num_timesteps
        record["learning_time_s"][k] = learning_time
        if score < t.best_score[role][k]:
            t.best_score[role][k], t.best_episode[role][k] = score, self.episode
            for name, value in mine.items():
                t.best_actor[role][name][k] = value[0]


def run_sb3(cfg: Any, out_dir: str | Path) -> dict:
    """Train ``cfg.learners`` SB3 models, evaluate them and write everything into ``out_dir`` (see the module
    docstring); returns the content of ``results.json``."""
    cfg = to_config(cfg)
    role = check_sb3_run(cfg)
    out = Path(out_dir)
    (out / "sb3").mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)  # SB3's small networks on a shared CPU: measured several times faster than 2 threads
    # The trainer keeps the books and never plays a tick: no compile (nor the log line deciding one).
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, compile=False))
    trainer = Trainer(cfg)
    L, E = trainer.L, trainer.E
    starts = learner_starts(trainer)
    rounds: dict[int, dict[str, np.ndarray]] = {}
    algorithm = ALGORITHMS[cfg.method.name]
    for k in range(L):
        env = make_env(cfg, role, starts[k])
        model = algorithm("MlpPolicy", env, seed=cfg.seed + k, device=cfg.device, verbose=0,
                          **cfg.method.sb3_kwargs())
        # SB3's default logger makes a folder of its own in the system's temporary directory on every learn: the run
        # writes only into its directory, and the trainer keeps the books.
        model.set_logger(Logger(folder=None, output_formats=[]))
        bookkeeping = Bookkeeping(trainer, role, k, rounds)
        start = time.perf_counter()
        model.learn(total_timesteps=E * trainer.game.max_steps, callback=bookkeeping)
        trainer.learning_time += time.perf_counter() - start - bookkeeping.eval_seconds
        trainer.eval_time += bookkeeping.eval_seconds
        trainer.steps[k] = model.num_timesteps
        trainer.agents[role].set_learner(k, policy_layers(model))  # the final controller
        write_with(out / "sb3" / f"learner_{k}.zip", model.save)
        log.info("%s learner %d (seed %d): %d episodes, %d steps, %.1f s", cfg.method.name, k, cfg.seed + k,
                 bookkeeping.episode - 1, model.num_timesteps, time.perf_counter() - start)
    trainer.episode.fill_(E + 1)
    trainer.eval_history = [{"episode": e, role: r["scores"], f"{role}_times": r["times"], "steps": r["steps"],
                             "learning_time_s": r["learning_time_s"]} for e, r in sorted(rounds.items())]

    logger = TensorBoardLogger(out / "tensorboard", trainer)
    for episode in range(1, E + 1):  # the charts the trainer's run would have written, in its order
        logger(trainer, episode)
        if episode in rounds:
            logger.on_evaluation(trainer, {"episode": episode, role: rounds[episode]["scores"]})
    trainer.logged_upto = E
    save_checkpoint(out / "last.pt", checkpoint_payload(trainer))
    save_checkpoint(out / "best.pt", checkpoint_payload(trainer, best=True))
    results = build_results(trainer)
    write_text(out / "results.json", json.dumps(results, indent=1))
    logger.finish(trainer, results)
    logger.close()
    print(summary_table(results, cfg))
    return results
