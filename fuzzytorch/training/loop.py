"""The training loop: L independent learners, each in its own game, stepped in lockstep as one batch.

Read it top to bottom: :class:`Trainer` builds the game and one agent per role, then :meth:`Trainer.train` runs
ticks until every learner has played its episodes.  Episodes end at different ticks for different learners;
everything per learner (its random numbers, its episode counter, its evaluation snapshots) depends only on that
learner, so learner ``k`` of a batch is exactly the single run with seed ``seed + k``, and a paused run resumes
exactly.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable

import numpy as np
import torch
from torch import Tensor

from fuzzytorch import rng
from fuzzytorch.agents import METHODS, make_agent
from fuzzytorch.agents.actor_critic import configured_inputs
from fuzzytorch.agents.base import Agent, masked_copy_
from fuzzytorch.agents.classical import ClassicalAgent
from fuzzytorch.games.protocol import Box, select
from fuzzytorch.training.config import Config
from fuzzytorch.training.engine import Engine, on_lanes, padded_lanes, write_into
from fuzzytorch.training.greedy import GreedyGames, GreedyPolicy
from fuzzytorch.training.scoring import default_select_positions, selection_scores, training_starts
from fuzzytorch.training.tick import Tick, TickState
from fuzzytorch.training.trainer_state import Divergence, load_trainer_state, trainer_state_dict

log = logging.getLogger("fuzzytorch")

# (training_starts, default_select_positions and selection_scores live in training/scoring.py; importable here too)
__all__ = ["AllLearnersDiverged", "Trainer", "TrainingInterrupted", "build_agent", "default_select_positions",
           "selection_scores", "training_starts"]


class AllLearnersDiverged(RuntimeError):
    """Every learner's parameters or TD error became non-finite: nothing is left to train."""


class TrainingInterrupted(KeyboardInterrupt):
    """Training stopped at once on request (``Trainer.abort_requested``, a second Ctrl-C), between two chunks of
    ticks: the trainer's state is whole (mid-episode), so a checkpoint of it resumes exactly."""


def build_agent(cfg: Config, role: str, game, keys: Tensor, dtype: torch.dtype, strategies: dict | None = None
                ) -> Agent:
    """The agent that plays ``role`` of ``game`` (a game of the protocol): the method's learner if the role learns,
    else the game's strategy for it (``cfg.game.strategies``).  A fuzzy method's inputs come from the role's
    observation space (:func:`~fuzzytorch.agents.actor_critic.configured_inputs`), its action bound from the action
    space; a method for a discrete action (``fql``) takes the role's observation and action spaces themselves."""
    strategies = cfg.game.strategies(game) if strategies is None else strategies
    if cfg.method.name == "classical" or role not in cfg.game.learning_roles:
        if role not in strategies:
            raise ValueError(f"the role {role!r} of game={cfg.game.name} has no strategy to play it: it must learn")
        return ClassicalAgent(strategies[role], cfg.learners)
    schedule = cfg.train.schedule_length  # "Max. Episodes" of eqs. (38)-(39)
    method = METHODS[cfg.method.name]
    if method.discrete_action:  # its sets and actions from the role's spaces
        extra = {"observation_space": game.observation_space(role), "action_space": game.action_space(role)}
    else:
        extra = {"max_steer": action_bound(game.action_space(role), role)}
    if method.observation_inputs:
        space = game.observation_space(role)
        names = game.agent_inputs(role) if hasattr(game, "agent_inputs") else space.names
        mirrored = game.mirrored(role) if hasattr(game, "mirrored") else None
        extra["inputs"] = configured_inputs(cfg.method, space, names, mirrored)
    stream = rng.role_stream(role, roles=tuple(game.roles))
    return make_agent(cfg.method, learners=cfg.learners, keys=keys, episodes=schedule, dtype=dtype,
                      device=cfg.device, stream=stream, **extra)


def action_bound(space, role: str) -> float:
    """The bound ``a`` of a symmetric one-dimensional continuous action ``[-a, a]`` (a steering limit, a torque)."""
    if not isinstance(space, Box) or len(space.names) != 1 or space.low[0] != -space.high[0]:
        raise ValueError(f"the fuzzy actor-critics need a one-dimensional action [-a, a]; the role {role!r} has "
                         f"{space}")
    return float(space.high[0])


class Trainer:
    """Trains ``cfg.learners`` learners of ``cfg.method`` on ``cfg.game``; see the module docstring."""

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        self.dtype = getattr(torch, cfg.dtype)
        self.device = torch.device(cfg.device)
        self.game = cfg.game.protocol_game(cfg, self.dtype)  # a game of the protocol
        self.roles = tuple(self.game.roles)
        L, E = cfg.learners, cfg.train.episodes
        self.L, self.E = L, E
        self.keys = rng.learner_keys(cfg.seed, L).to(self.device)
        self.strategies = cfg.game.strategies(self.game)  # the roles that do not learn
        self.agents = {role: build_agent(cfg, role, self.game, self.keys, self.dtype, self.strategies)
                       for role in self.roles}
        self.learning = [role for role in self.roles if self.agents[role].learns]
        self.scoring = cfg.game.scoring(cfg, self.game, self.strategies, self.dtype, self.device)
        self.select_positions = getattr(self.scoring, "positions", None)  # the two-car game's selection starts

        # Per-learner counters.  episode: the episode being played (1-based); steps: ticks played in total.
        self.episode = torch.ones(L, dtype=torch.int64, device=self.device)
        self.steps = torch.zeros(L, dtype=torch.int64, device=self.device)
        self.frozen = torch.zeros(L, dtype=torch.bool, device=self.device)  # diverged
        self.paused = torch.zeros(L, dtype=torch.bool, device=self.device)  # stopped at an episode end
        # what runs eagerly between chunks runs on the compiled code's padded lanes too (training/engine.on_lanes)
        self.lanes = padded_lanes(L) if getattr(self.game, "pure", True) else L
        self.state = self._on_lanes(self.game.reset, self.keys, self.episode)
        self.episode_return = torch.zeros(L, dtype=self.dtype, device=self.device)
        self.episode_td = torch.zeros(L, dtype=self.dtype, device=self.device)

        # Per-learner, per-episode records (host side, filled as episodes end).
        self.capture_step = np.full((L, E), -1, dtype=np.int64)
        self.returns = np.full((L, E), np.nan)
        self.td_abs = np.full((L, E), np.nan)
        self.lengths = np.zeros((L, E), dtype=np.int64)
        self.divergences: list[Divergence] = []
        # What the agents track per episode (agent.episode_statistics, per tick: e.g. the share of clipped
        # actions), role -> name -> (L, E); and, for the learners of `log.learners`, their controller at the end of
        # each of their episodes, role -> parameter -> (len(watched), E, …).
        self.agent_stats: dict[str, dict[str, np.ndarray]] = {role: {} for role in self.roles}
        self.watched = list(cfg.log.learners)
        self.watched_controllers: dict[str, dict[str, np.ndarray]] = {role: {} for role in self.roles}

        # Best controller per learner and role, chosen by greedy evaluation every `eval.every` episodes.
        self.best_score = {role: np.full(L, np.inf) for role in self.learning}
        self.best_episode = {role: np.zeros(L, dtype=np.int64) for role in self.learning}
        self.best_actor = {role: self.agents[role].controller() for role in self.learning}
        self.pending: dict[int, dict] = {}  # evaluation round -> controller snapshots and who submitted
        self.eval_history: list[dict] = []
        self.last_good = {role: _clone(self.agents[role].state()) for role in self.learning}

        self.learning_time = 0.0
        self.eval_time = 0.0
        self._compile_before = 0.0  # compile seconds of a resumed run's earlier processes
        self.logged_upto = 0
        self.stop_requested = False  # pause every learner at its next episode end
        self.abort_requested = False  # stop after the current chunk of ticks (TrainingInterrupted)
        self.callbacks: list = []  # called as cb(trainer, episode) when every learner has finished `episode`
        # The return logged is the first learning role's (on the two-car game the pursuer's, eq. (37), unless only
        # the evader learns).
        self.return_role = self.learning[0] if self.learning else self.roles[0]
        self.tick_function = Tick(self.game, self.agents, return_role=self.return_role)
        self.engine = self._engine()
        # the selection games and the final evaluation: learners x starts in one batch, compiled as the ticks are
        self.greedy = GreedyGames(L, self.engine_name == "compiled" and bool(self.learning),
                                  lambda lanes: self._tick_for(lanes).agents, share=self._tick_key())
        if hasattr(self.scoring, "games"):
            self.scoring.games = self.greedy
        for role in self.learning:
            self._begin_episodes(role, torch.ones(L, dtype=torch.bool, device=self.device))

    # ------------------------------------------------------------------ helpers
    def _engine(self) -> Engine:
        """The engine: compiled unless ``train.compile=false`` (or the game has side effects: a Gymnasium env, eager
        one tick a call), on learner lanes padded so that learner ``k``'s numbers do not depend on the batch."""
        if not getattr(self.game, "pure", True):
            log.info("engine: eager, one tick a call (the game is not a torch function)")
            return Engine(self.tick_function, self.L, 1, compile=False)
        engine = Engine(self.tick_function, self.L, self.cfg.train.chunk, self.cfg.train.compile,
                        lanes_tick=self._tick_for, share=self._tick_key())
        if not self.learning:  # nothing learns (the classical strategies): no tick is played
            return engine
        if engine.compiled:
            log.info("engine: compiled, %d learners on %d lanes (train.compile=false plays the same ticks eagerly, "
                     "to float rounding)", self.L, engine.lanes)
        else:
            log.info("engine: eager (train.compile=false)")
        return engine

    def _tick_key(self) -> str:
        """What the tick computes besides its state: the configuration without the seed, the learner count and the
        settings that never enter a tick (budget, evaluation, logging), with the learning-rate schedule's length
        and the thread count the code is compiled for (:class:`~fuzzytorch.training.engine.Engine`'s ``share``)."""
        cfg = dataclasses.asdict(self.cfg)
        for key in ("seed", "learners", "eval", "log", "resume"):
            cfg.pop(key, None)
        train = cfg["train"]
        for key in ("episodes", "stop_after", "schedule_episodes", "checkpoint_every", "progress"):
            train.pop(key)
        train["schedule_length"] = self.cfg.train.schedule_length
        classes = [f"{type(x).__module__}.{type(x).__qualname__}" for x in (self.game, *self.agents.values())]
        return repr((cfg, torch.get_num_threads(), classes))

    def _tick_for(self, lanes: int) -> Tick:
        """The same tick for ``lanes`` learners: the game and its agents built for that many (the engine's padded
        lanes; the agents are shells, every tensor they learn with comes from the state it passes)."""
        cfg = dataclasses.replace(self.cfg, learners=lanes, log=dataclasses.replace(self.cfg.log, learners=[]))
        keys = rng.learner_keys(cfg.seed, lanes).to(self.device)
        agents = {role: build_agent(cfg, role, self.game, keys, self.dtype, self.strategies) for role in self.roles}
        return Tick(self.game, agents, return_role=self.return_role)

    @property
    def engine_name(self) -> str | None:
        """``"compiled"`` or ``"eager"``: how the ticks of this run are played (after a failed compile, eager); None
        for a method that trains outside the engine (Stable-Baselines3's: the trainer only keeps its books)."""
        if METHODS[self.cfg.method.name].runner is not None:
            return None
        return "compiled" if self.engine.compiled else "eager"

    def _starts_for(self, episode: Tensor) -> Tensor:
        """The two-car game: each learner's evader start for ``episode`` (drawn from the 64 training starts by its
        own key; :meth:`~fuzzytorch.games.two_cars.TwoCarGame.start_positions`)."""
        return self.game.start_positions(self.keys, episode)

    @property
    def compile_time(self) -> float:
        """Seconds compiling (the chunk, the greedy games), this process's and a resumed run's earlier ones."""
        return self._compile_before + self.engine.compile_seconds + self.greedy.compile_seconds

    @compile_time.setter
    def compile_time(self, seconds: float) -> None:  # (a checkpoint's)
        self._compile_before = seconds - self.engine.compile_seconds - self.greedy.compile_seconds

    @property
    def finished(self) -> Tensor:
        return self.episode > self.E

    @property
    def running(self) -> Tensor:
        return ~(self.finished | self.frozen | self.paused)

    def completed_episodes(self) -> int:
        """Episodes that every learner still training (not diverged) has finished; with every learner diverged,
        the episodes that all of them finished."""
        alive = ~self.frozen
        done = self.episode - 1
        return int(done[alive].min()) if bool(alive.any()) else int(done.min())

    def status(self) -> str:
        """``"finished"`` (every learner still training played its ``E`` episodes), ``"paused"`` (some stopped at an
        episode end before: ``train.stop_after``, Ctrl-C) or ``"diverged"`` (every learner diverged).  A run in which
        nothing learns (the classical strategies) is finished."""
        if not self.learning:
            return "finished"
        if bool(self.frozen.all()):
            return "diverged"
        return "finished" if bool((self.finished | self.frozen).all()) else "paused"

    # ------------------------------------------------------------------ the loop
    def train(self) -> None:
        """Run chunks of ticks until every learner has finished, diverged or paused (``train.stop_after``,
        :attr:`stop_requested`); raises :class:`TrainingInterrupted` after the chunk in which
        :attr:`abort_requested` was set."""
        self._resume_paused()
        while bool(self.running.any()):
            self.step()
            if self.abort_requested:
                self.abort_requested = False
                raise TrainingInterrupted(f"stopped at once after episode {self.completed_episodes()}")
        self._evaluate_ready_rounds()

    def step(self, ticks: int | None = None) -> tuple[Tensor, Tensor, Tensor]:
        """One iteration of :meth:`train`: a chunk of the engine (or ``ticks`` eager ticks), then the episodes
        that ended and the learners that diverged are handled (records, evaluations, restarts).

        Returns bool ``(L,)`` masks: episodes that ended, ended by capture, learners that diverged."""
        start, eval_before, compile_before = time.perf_counter(), self.eval_time, self.compile_time
        if ticks is None:
            result = self.engine.run(self.tick_state(), self.running)  # updates the tensors in place
            ended, captured, bad = result.ended, result.captured, result.bad
        else:
            ended, captured, bad = self._eager_ticks(ticks)
        if bool(bad.any()):
            self._freeze(bad)
        if bool(ended.any()):
            self._end_episodes(ended & ~bad, captured)
        self.learning_time += (time.perf_counter() - start - (self.eval_time - eval_before)
                               - (self.compile_time - compile_before))
        return ended, captured, bad

    def tick_state(self) -> TickState:
        """What the engine plays from and writes into: the games, every agent's state, the counters (the tensors
        of this trainer and its agents themselves, not copies)."""
        return TickState(self.state, {role: agent.state() for role, agent in self.agents.items()}, self.steps,
                         self.episode_return, self.episode_td)

    def tick(self) -> tuple[Tensor, Tensor, Tensor]:
        """One eager tick of every running learner, episode ends handled (``step(ticks=1)``; for tests and
        inspection)."""
        return self.step(ticks=1)

    def _eager_ticks(self, ticks: int) -> tuple[Tensor, Tensor, Tensor]:
        live = self.tick_state()
        ended = torch.zeros_like(self.running)
        captured, bad = ended.clone(), ended.clone()
        with torch.no_grad():
            for _ in range(ticks):
                active = self.running & ~ended & ~bad
                if not bool(active.any()):
                    break
                result = self.tick_function(live, active)
                write_into(live, result.state)
                ended, captured, bad = ended | result.ended, captured | result.captured, bad | result.bad
        return ended, captured, bad

    def _end_episodes(self, ended: Tensor, captured: Tensor) -> None:
        """Record the finished episodes, submit evaluation snapshots, and start the next episodes."""
        idx = ended.nonzero().view(-1)
        learners = idx.cpu().numpy()
        done_episode = self.episode[idx].cpu().numpy()  # 1-based episode that just ended
        length = self.state.steps[idx].cpu().numpy()
        cols = done_episode - 1
        self.lengths[learners, cols] = length
        self.capture_step[learners, cols] = np.where(captured[idx].cpu().numpy(), length, -1)
        self.returns[learners, cols] = self.episode_return[idx].cpu().numpy()
        self.td_abs[learners, cols] = (self.episode_td[idx].cpu().numpy() / np.maximum(length, 1))
        self._record_agent_episodes(idx, learners, cols, length)

        # The state is checked at every episode end; a learner that went non-finite is frozen and restored.
        bad = torch.zeros_like(ended)
        for role in self.learning:
            for mask in self.agents[role].nonfinite().values():
                bad |= ended & mask
        if bool(bad.any()):
            self._freeze(bad)
            ended = ended & ~bad

        every = self.cfg.eval.every
        if every > 0 and self.learning:
            submit = ended & (self.episode % every == 0)
            if bool(submit.any()):
                self._submit_snapshots(submit)

        self.episode = torch.where(ended, self.episode + 1, self.episode)
        stop_after = self.cfg.train.stop_after
        pause = ended & ~self.finished
        if stop_after is not None or self.stop_requested:
            limit = self.episode > (stop_after if stop_after is not None else 0)
            self.paused |= pause & (limit | self.stop_requested)
        restart = ended & ~self.finished & ~self.paused
        if bool(restart.any()):
            self._restart(restart)
        self.episode_return = torch.where(ended, torch.zeros_like(self.episode_return), self.episode_return)
        self.episode_td = torch.where(ended, torch.zeros_like(self.episode_td), self.episode_td)
        if every > 0 and self.pending:
            self._evaluate_ready_rounds()
        self._episodes_completed()

    def _record_agent_episodes(self, idx: Tensor, learners: np.ndarray, cols: np.ndarray, length: np.ndarray) -> None:
        """Per-episode agent statistics of the learners that just ended an episode; the watched ones' controllers."""
        watched = [(i, self.watched.index(k)) for i, k in enumerate(learners.tolist()) if k in self.watched]
        for role in self.learning:
            agent = self.agents[role]
            state = agent.state()
            for name, value in agent.episode_statistics(state).items():
                table = self.agent_stats[role].setdefault(name, np.full((self.L, self.E), np.nan))
                table[learners, cols] = value[idx].cpu().numpy() / np.maximum(length, 1)
            if watched:
                for name, value in agent.controller(state).items():
                    table = self.watched_controllers[role].setdefault(
                        name, np.full((len(self.watched), self.E, *value.shape[1:]), np.nan))
                    for i, w in watched:
                        table[w, cols[i]] = value[idx[i]].cpu().numpy()

    def _restart(self, mask: Tensor) -> None:
        """New games and new episodes for the learners in ``mask``."""
        self.state = select(mask, self._on_lanes(self.game.reset, self.keys, self.episode), self.state)
        for role in self.learning:
            self._begin_episodes(role, mask)
            for name, value in self.agents[role].state().items():
                masked_copy_(self.last_good[role][name], value, mask)

    def _begin_episodes(self, role: str, mask: Tensor) -> None:
        agent = self.agents[role]
        with torch.no_grad():
            agent.load_state(self._on_lanes(agent.begin_episode, agent.state(), mask, self.episode))

    def _on_lanes(self, function: Callable[..., object], *args: object) -> object:
        """``function(*args)`` on :attr:`lanes` learner lanes (:func:`~fuzzytorch.training.engine.on_lanes`), so
        that learner ``k``'s numbers do not depend on the batch."""
        return on_lanes(self.lanes, self.L, function, *args)

    def _resume_paused(self) -> None:
        """Learners paused at an episode end (a stopped run, now resumed) start their next episode."""
        restart = self.paused & ~self.finished & ~self.frozen
        self.paused = torch.zeros_like(self.paused)
        self.stop_requested = False
        if bool(restart.any()):
            self._restart(restart)

    def _freeze(self, bad: Tensor) -> None:
        """Freeze diverged learners: report them and put back their last finite parameters."""
        names: dict[int, tuple[str, list[str]]] = {}
        for role in self.learning:
            agent = self.agents[role]
            for name, mask in agent.nonfinite().items():
                for k in (bad & mask).nonzero().view(-1).tolist():
                    names.setdefault(k, (role, []))[1].append(name)
            agent.load_state(self.last_good[role], bad)
        for k in bad.nonzero().view(-1).tolist():
            role, params = names.get(k, (self.learning[0], ["td_error"]))
            divergence = Divergence(k, int(self.episode[k]), role, params)
            self.divergences.append(divergence)
            log.warning("learner %d diverged in episode %d (%s: %s non-finite); frozen, its last finite "
                        "parameters restored", k, divergence.episode, role, ", ".join(params))
            for cb in self.callbacks:
                getattr(cb, "on_divergence", lambda *a: None)(self, divergence)
        self.frozen |= bad
        if bool(self.frozen.all()):
            raise AllLearnersDiverged(
                f"all {self.L} learners diverged (non-finite parameters or TD error); first: "
                f"{self.divergences[0].as_dict()}. Lower the learning rates.")

    # ------------------------------------------------------------------ best controller
    def _submit_snapshots(self, mask: Tensor) -> None:
        rounds = (self.episode[mask] // self.cfg.eval.every).unique().tolist()
        for r in rounds:
            slot = self.pending.setdefault(r, {
                "submitted": torch.zeros_like(mask),
                "actor": {role: self.agents[role].controller() for role in self.learning},
                "steps": torch.zeros_like(self.steps),  # each learner's own steps when it took its snapshot
            })
            who = mask & (self.episode // self.cfg.eval.every == r)
            for role in self.learning:
                current = self.agents[role].controller()
                for name, value in current.items():
                    masked_copy_(slot["actor"][role][name], value, who)
            slot["steps"] = torch.where(who, self.steps, slot["steps"])
            slot["submitted"] |= who

    def _evaluate_ready_rounds(self) -> None:
        """Evaluate every round that no learner still owes (paused learners owe theirs until resumed)."""
        every = self.cfg.eval.every
        for r in sorted(self.pending):
            if not bool((~self.frozen & (self.episode <= r * every)).any()):
                self._evaluate_round(r, self.pending.pop(r))

    def _evaluate_round(self, r: int, slot: dict) -> None:
        start, compile_before = time.perf_counter(), self.greedy.compile_seconds
        mask = slot["submitted"].cpu().numpy()
        # Besides the scores: the values behind them per selection start (two-car: capture times, NaN without
        # capture; other games: returns) and each learner's own environment steps at the snapshot, and the training
        # wall time so far (learning-speed curves).
        record = {"episode": r * self.cfg.eval.every, "learning_time_s": self.learning_time,
                  "steps": np.where(mask, slot["steps"].cpu().numpy(), -1).astype(float)}
        for role in self.learning:
            scores, values = self.scoring.score(role, GreedyPolicy.of(self.agents[role], slot["actor"][role]))
            record.update({key: np.where(mask[:, None], value, np.nan) for key, value in values.items()})
            better = mask & (scores < self.best_score[role])
            self.best_score[role] = np.where(better, scores, self.best_score[role])
            self.best_episode[role] = np.where(better, r * self.cfg.eval.every, self.best_episode[role])
            better_t = torch.as_tensor(better, device=self.device)
            for name, value in slot["actor"][role].items():
                masked_copy_(self.best_actor[role][name], value, better_t)
            record[role] = np.where(mask, scores, np.nan)
        self.eval_history.append(record)
        self.eval_time += time.perf_counter() - start - (self.greedy.compile_seconds - compile_before)
        for cb in self.callbacks:
            getattr(cb, "on_evaluation", lambda *a: None)(self, record)

    def selection_scores(self, role: str, controller: dict[str, Tensor]) -> np.ndarray:
        """The score of ``controller`` playing ``role`` (lower is better; :attr:`scoring`): on the two-car game the
        mean capture time against the classical opponent on the selection starts (the evader's score is its
        negative; a game without capture counts as twice the time limit)."""
        return self.scoring.score(role, GreedyPolicy.of(self.agents[role], controller))[0]

    def evaluate(self, role_policies: dict, positions: list[list[float]]) -> list[list[float | None]]:
        """The two-car game: capture times ``[L][S]`` with the given learned policies (others classical) from
        ``positions``."""
        return self.scoring.evaluate(role_policies, positions)

    def _episodes_completed(self) -> None:
        done = self.completed_episodes()
        while self.logged_upto < done:
            self.logged_upto += 1
            for cb in self.callbacks:
                cb(self, self.logged_upto)

    # ------------------------------------------------------------------ summaries
    def episode_stats(self, episode: int) -> dict[str, np.ndarray]:
        """Per-learner statistics of ``episode`` (1-based), NaN for learners that did not play it."""
        col = episode - 1
        steps = self.capture_step[:, col]
        return {
            # the time to the game's end by termination (capture): in seconds, or in ticks for a game without T
            "capture_time": np.where(steps >= 0, steps * getattr(self.game, "time_step", 1.0), np.nan),
            "captured": (steps >= 0).astype(float),
            "return": self.returns[:, col],
            "td_error": self.td_abs[:, col],
            **{f"{role}/{name}": table[:, col] for role in self.learning
               for name, table in self.agent_stats[role].items()},
        }

    def total_steps(self) -> int:
        return int(self.steps.sum())

    def state_dict(self) -> dict:
        """Everything needed to resume exactly (agents, games, counters, records, best controllers)."""
        return trainer_state_dict(self)

    def load_state_dict(self, state: dict) -> None:
        load_trainer_state(self, state)


def _clone(state: dict[str, Tensor]) -> dict[str, Tensor]:
    return {k: v.clone() for k, v in state.items()}
