"""The training loop: L independent learners, each in its own game, stepped in lockstep as one batch.

Read it top to bottom: :class:`Trainer` builds the game and one agent per role, then :meth:`Trainer.train` runs
ticks until every learner has played its episodes.  Episodes end at different ticks for different learners;
everything per learner (its random numbers, its episode counter, its evaluation snapshots) depends only on that
learner, so learner ``k`` of a batch is exactly the single run with seed ``seed + k``, and a paused run resumes
exactly.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from fuzzytorch import rng
from fuzzytorch.agents import make_agent
from fuzzytorch.agents.base import Agent, masked_copy_
from fuzzytorch.agents.classical import ClassicalAgent
from fuzzytorch.games import PursuitEvasion, capture_times, classical_policies
from fuzzytorch.training.config import Config
from fuzzytorch.training.engine import Engine
from fuzzytorch.training.tick import ROLES, Tick, TickResult, TickState

log = logging.getLogger("fuzzytorch")


class AllLearnersDiverged(RuntimeError):
    """Every learner's parameters or TD error became non-finite: nothing is left to train."""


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


def build_agent(cfg: Config, role: str, game: PursuitEvasion, keys: Tensor, dtype: torch.dtype) -> Agent:
    """The agent that plays ``role``: the method's learner if the role learns, else the classical strategy."""
    pursuer, evader = classical_policies(game)
    classical = ClassicalAgent(pursuer if role == "pursuer" else evader, cfg.learners)
    if cfg.method.name == "classical" or role not in cfg.game.learning_roles:
        return classical
    max_steer = game.pursuer_max_steer if role == "pursuer" else game.evader_max_steer
    stream = rng.EXPLORATION if role == "pursuer" else rng.EXPLORATION + 100
    return make_agent(cfg.method, learners=cfg.learners, keys=keys, max_steer=max_steer,
                      episodes=cfg.train.episodes, dtype=dtype, device=cfg.device, stream=stream)


@dataclass
class Divergence:
    learner: int
    episode: int
    role: str
    parameters: list[str]

    def as_dict(self) -> dict:
        return {"learner": self.learner, "episode": self.episode, "role": self.role, "parameters": self.parameters}


class Trainer:
    """Trains ``cfg.learners`` learners of ``cfg.method`` on ``cfg.game``; see the module docstring."""

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        self.dtype = getattr(torch, cfg.dtype)
        self.device = torch.device(cfg.device)
        self.game = cfg.game.build()
        L, E = cfg.learners, cfg.train.episodes
        self.L, self.E = L, E
        self.keys = rng.learner_keys(cfg.seed, L).to(self.device)
        self.starts = torch.tensor(training_starts(cfg.train.start_grid, cfg.train.start_extent),
                                   dtype=self.dtype, device=self.device)
        self.select_positions = cfg.eval.select_positions or default_select_positions(cfg.train.start_grid,
                                                                                        cfg.train.start_extent)
        self.agents = {role: build_agent(cfg, role, self.game, self.keys, self.dtype) for role in ROLES}
        self.learning = [role for role in ROLES if self.agents[role].learns]

        # Per-learner counters.  episode: the episode being played (1-based); steps: ticks played in total.
        self.episode = torch.ones(L, dtype=torch.int64, device=self.device)
        self.steps = torch.zeros(L, dtype=torch.int64, device=self.device)
        self.frozen = torch.zeros(L, dtype=torch.bool, device=self.device)  # diverged
        self.paused = torch.zeros(L, dtype=torch.bool, device=self.device)  # stopped at an episode end
        self.state = self.game.initial_state(self._starts_for(self.episode))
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
        self.agent_stats: dict[str, dict[str, np.ndarray]] = {role: {} for role in ROLES}
        self.watched = list(cfg.log.learners)
        self.watched_controllers: dict[str, dict[str, np.ndarray]] = {role: {} for role in ROLES}

        # Best controller per learner and role, chosen by greedy evaluation every `eval.every` episodes.
        self.best_score = {role: np.full(L, np.inf) for role in self.learning}
        self.best_episode = {role: np.zeros(L, dtype=np.int64) for role in self.learning}
        self.best_actor = {role: self.agents[role].controller() for role in self.learning}
        self.pending: dict[int, dict] = {}  # evaluation round -> controller snapshots and who submitted
        self.eval_history: list[dict] = []
        self.last_good = {role: _clone(self.agents[role].state()) for role in self.learning}

        self.learning_time = 0.0
        self.eval_time = 0.0
        self.compile_time = 0.0
        self.logged_upto = 0
        self.stop_requested = False
        self.callbacks: list = []  # called as cb(trainer, episode) when every learner has finished `episode`
        # The return logged is the pursuer's (eq. (37)) unless only the evader learns.
        self.return_sign = -1.0 if self.learning == ["evader"] else 1.0
        self.tick_function = Tick(self.game, self.agents, self.return_sign)
        budget = (cfg.train.stop_after or E) * self.game.max_steps  # ticks, at most
        self.engine = Engine(self.tick_function, L, cfg.train.chunk, cfg.train.compile, work_ticks=budget)
        for role in self.learning:
            self._begin_episodes(role, torch.ones(L, dtype=torch.bool, device=self.device))

    # ------------------------------------------------------------------ helpers
    def _starts_for(self, episode: Tensor) -> Tensor:
        """Each learner's evader start for ``episode``: drawn from the 64 training starts by its own key."""
        index = rng.randint(self.keys, rng.EVADER_START, episode, self.starts.shape[0])
        return self.starts[index]

    @property
    def finished(self) -> Tensor:
        return self.episode > self.E

    @property
    def running(self) -> Tensor:
        return ~(self.finished | self.frozen | self.paused)

    def completed_episodes(self) -> int:
        """Episodes that every learner still training (not diverged) has finished."""
        alive = ~self.frozen
        return int((self.episode[alive] - 1).min()) if bool(alive.any()) else self.E

    # ------------------------------------------------------------------ the loop
    def train(self) -> None:
        """Run chunks of ticks until every learner has finished, diverged or paused (``train.stop_after``,
        Ctrl-C)."""
        self._resume_paused()
        while bool(self.running.any()):
            start, eval_before = time.perf_counter(), self.eval_time
            compile_before = self.engine.compile_seconds
            result = self.engine.run(self.tick_state(), self.running)
            self._apply(result)
            ended, captured, bad = result.ended, result.captured, result.bad
            if bool(bad.any()):
                self._freeze(bad)
            if bool(ended.any()):
                self._end_episodes(ended & ~bad, captured)
            self.compile_time += self.engine.compile_seconds - compile_before
            # evaluation and compile excluded: learning time is the time spent playing and learning
            self.learning_time += (time.perf_counter() - start - (self.eval_time - eval_before)
                                   - (self.engine.compile_seconds - compile_before))
        self._evaluate_ready_rounds()

    def tick_state(self) -> TickState:
        """What the engine plays from: the games, every agent's state, the counters (tensors of this trainer and
        its agents, not copies)."""
        return TickState(self.state, {role: agent.state() for role, agent in self.agents.items()}, self.steps,
                         self.episode_return, self.episode_td)

    def _apply(self, result: TickResult) -> None:
        s = result.state
        self.state, self.steps = s.game, s.steps
        self.episode_return, self.episode_td = s.episode_return, s.episode_td
        for role, agent in self.agents.items():
            agent.load_state(s.agents[role])

    def tick(self) -> tuple[Tensor, Tensor, Tensor]:
        """One tick of every running learner, eagerly (the engine's unit of work; for tests and inspection).

        Returns bool ``(L,)`` masks: episodes that ended, ended by capture, and learners whose TD error became
        non-finite.  The caller handles them as :meth:`train` does.
        """
        with torch.no_grad():
            result = self.tick_function(self.tick_state(), self.running)
        self._apply(result)
        return result.ended, result.captured, result.bad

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
        self.state = self.game.reset(self.state, mask, self._starts_for(self.episode))
        for role in self.learning:
            self._begin_episodes(role, mask)
            for name, value in self.agents[role].state().items():
                masked_copy_(self.last_good[role][name], value, mask)

    def _begin_episodes(self, role: str, mask: Tensor) -> None:
        agent = self.agents[role]
        with torch.no_grad():
            agent.load_state(agent.begin_episode(agent.state(), mask, self.episode))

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
            })
            who = mask & (self.episode // self.cfg.eval.every == r)
            for role in self.learning:
                current = self.agents[role].controller()
                for name, value in current.items():
                    masked_copy_(slot["actor"][role][name], value, who)
            slot["submitted"] |= who

    def _evaluate_ready_rounds(self) -> None:
        """Evaluate every round that no learner still owes (paused learners owe theirs until resumed)."""
        every = self.cfg.eval.every
        for r in sorted(self.pending):
            if not bool((~self.frozen & (self.episode <= r * every)).any()):
                self._evaluate_round(r, self.pending.pop(r))

    def _evaluate_round(self, r: int, slot: dict) -> None:
        start = time.perf_counter()
        mask = slot["submitted"].cpu().numpy()
        record = {"episode": r * self.cfg.eval.every}
        for role in self.learning:
            scores = self._selection_scores(role, slot["actor"][role])
            better = mask & (scores < self.best_score[role])
            self.best_score[role] = np.where(better, scores, self.best_score[role])
            self.best_episode[role] = np.where(better, r * self.cfg.eval.every, self.best_episode[role])
            better_t = torch.as_tensor(better, device=self.device)
            for name, value in slot["actor"][role].items():
                masked_copy_(self.best_actor[role][name], value, better_t)
            record[role] = np.where(mask, scores, np.nan)
        self.eval_history.append(record)
        self.eval_time += time.perf_counter() - start
        for cb in self.callbacks:
            getattr(cb, "on_evaluation", lambda *a: None)(self, record)

    def _selection_scores(self, role: str, actor_state: dict[str, Tensor]) -> np.ndarray:
        """Mean capture time against the classical opponent on the selection starts (lower is better for the
        pursuer; the evader's score is its negative).  A game without capture counts as twice the time limit."""
        times = self.evaluate(role_policies={role: self.agents[role].policy(actor_state)},
                              positions=self.select_positions)
        limit = 2 * self.game.max_steps * self.game.time_step
        values = np.array([[limit if t is None else t for t in row] for row in times]).mean(1)
        return values if role == "pursuer" else -values

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, role_policies: dict, positions: list[list[float]]) -> list[list[float | None]]:
        """Capture times ``[L][S]`` with the given learned policies (others classical) from ``positions``."""
        pursuer, evader = classical_policies(self.game)
        p = role_policies.get("pursuer", pursuer)
        e = role_policies.get("evader", evader)
        starts = torch.tensor(positions, dtype=self.dtype, device=self.device)
        return capture_times(self.game, p, e, starts, learners=self.L)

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
            "capture_time": np.where(steps >= 0, steps * self.game.time_step, np.nan),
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
        return {
            "agents": {role: agent.state_dict() for role, agent in self.agents.items()},
            "game_state": {k: v.clone() for k, v in self.state._asdict().items()},
            "counters": {"episode": self.episode.clone(), "steps": self.steps.clone(),
                         "frozen": self.frozen.clone(), "paused": self.paused.clone(),
                         "episode_return": self.episode_return.clone(), "episode_td": self.episode_td.clone()},
            "records": {"capture_step": torch.from_numpy(self.capture_step.copy()),
                        "returns": torch.from_numpy(self.returns.copy()),
                        "td_abs": torch.from_numpy(self.td_abs.copy()),
                        "lengths": torch.from_numpy(self.lengths.copy()),
                        "agent_stats": {role: {k: torch.from_numpy(v.copy()) for k, v in stats.items()}
                                        for role, stats in self.agent_stats.items()},
                        "watched": {role: {k: torch.from_numpy(v.copy()) for k, v in c.items()}
                                    for role, c in self.watched_controllers.items()}},
            "best": {role: {"score": torch.from_numpy(self.best_score[role].copy()),
                            "episode": torch.from_numpy(self.best_episode[role].copy()),
                            "actor": {k: v.clone() for k, v in self.best_actor[role].items()}}
                     for role in self.learning},
            "last_good": self.last_good,
            "pending": self.pending,
            "eval_history": [{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in rec.items()}
                             for rec in self.eval_history],
            "divergences": [d.as_dict() for d in self.divergences],
            "time": {"learning": self.learning_time, "eval": self.eval_time, "compile": self.compile_time},
            "logged_upto": self.logged_upto,
            "rng": {"torch": torch.get_rng_state(), "keys": self.keys.clone()},
        }

    def load_state_dict(self, state: dict) -> None:
        for role, agent in self.agents.items():
            agent.load_state_dict(state["agents"][role])
        self.state = type(self.state)(**state["game_state"])
        c = state["counters"]
        self.episode, self.steps = c["episode"].clone(), c["steps"].clone()
        self.frozen, self.paused = c["frozen"].clone(), c["paused"].clone()
        self.episode_return, self.episode_td = c["episode_return"].clone(), c["episode_td"].clone()
        r = state["records"]
        self.capture_step, self.returns = r["capture_step"].numpy().copy(), r["returns"].numpy().copy()
        self.td_abs, self.lengths = r["td_abs"].numpy().copy(), r["lengths"].numpy().copy()
        for key, target in (("agent_stats", self.agent_stats), ("watched", self.watched_controllers)):
            for role, tables in r.get(key, {}).items():
                target[role] = {k: v.numpy().copy() for k, v in tables.items()}
        for role in self.learning:
            b = state["best"][role]
            self.best_score[role] = b["score"].numpy().copy()
            self.best_episode[role] = b["episode"].numpy().copy()
            self.best_actor[role] = {k: v.clone() for k, v in b["actor"].items()}
        self.last_good = state["last_good"]
        self.pending = state["pending"]
        self.eval_history = [{k: (np.array(v, dtype=float) if isinstance(v, list) else v) for k, v in rec.items()}
                             for rec in state["eval_history"]]
        self.divergences = [Divergence(**d) for d in state["divergences"]]
        self.learning_time, self.eval_time = state["time"]["learning"], state["time"]["eval"]
        self.compile_time = state["time"].get("compile", 0.0)
        self.logged_upto = state["logged_upto"]
        torch.set_rng_state(state["rng"]["torch"])
        if not torch.equal(state["rng"]["keys"].to(self.keys.device), self.keys):
            raise ValueError("the checkpoint was written by a run with another seed or number of learners")


def _clone(state: dict[str, Tensor]) -> dict[str, Tensor]:
    return {k: v.clone() for k, v in state.items()}
