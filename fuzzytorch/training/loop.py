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
from fuzzytorch.training.engine import Engine, write_into
from fuzzytorch.training.tick import ROLES, Tick, TickState

log = logging.getLogger("fuzzytorch")


class AllLearnersDiverged(RuntimeError):
    """Every learner's parameters or TD error became non-finite: nothing is left to train."""


class TrainingInterrupted(KeyboardInterrupt):
    """Training stopped at once on request (``Trainer.abort_requested``, a second Ctrl-C), between two chunks of
    ticks: the trainer's state is whole (mid-episode), so a checkpoint of it resumes exactly."""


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


def selection_scores(game: PursuitEvasion, times: list[list[float | None]], role: str) -> np.ndarray:
    """Each learner's score ``(L,)`` from its capture times ``[L][S]`` against the classical opponent on the
    selection starts: the mean capture time (lower is better for the pursuer; the evader's score is its negative),
    a game without capture counting as twice the time limit."""
    limit = 2 * game.max_steps * game.time_step
    values = np.array([[limit if t is None else t for t in row] for row in times]).mean(1)
    return values if role == "pursuer" else -values


def build_agent(cfg: Config, role: str, game: PursuitEvasion, keys: Tensor, dtype: torch.dtype) -> Agent:
    """The agent that plays ``role``: the method's learner if the role learns, else the classical strategy."""
    pursuer, evader = classical_policies(game)
    classical = ClassicalAgent(pursuer if role == "pursuer" else evader, cfg.learners)
    if cfg.method.name == "classical" or role not in cfg.game.learning_roles:
        return classical
    max_steer = game.pursuer_max_steer if role == "pursuer" else game.evader_max_steer
    schedule = cfg.train.schedule_length  # "Max. Episodes" of eqs. (38)-(39)
    extra = {"distance_range": cfg.game.distance_range} if role in cfg.game.distance_input else {}
    return make_agent(cfg.method, learners=cfg.learners, keys=keys, max_steer=max_steer,
                      episodes=schedule, dtype=dtype, device=cfg.device, stream=rng.role_stream(role), **extra)


# Copies of every agent's state that a trainer holds at its peak: the state, the last finite one, the best
# controller, an evaluation round's snapshot, the engine's packed carry (in and out), and the temporaries of a tick
# and of the greedy evaluations (measured: 0.9-1.9x the real peak of the three methods at 5000-20000 learners).
STATE_COPIES = 24
RECORD_BYTES = 5 * 8  # the four (L, E) records and an agent statistic (QLFIS: clipped ticks), 8 bytes each


def estimate_memory(cfg: Config) -> int:
    """About how many bytes a :class:`Trainer` of ``cfg`` needs: per learner, its records of every episode (twice:
    a checkpoint copies them) and :data:`STATE_COPIES` copies of its agents' state, times ``cfg.learners``."""
    import dataclasses

    one = dataclasses.replace(cfg, learners=1, log=dataclasses.replace(cfg.log, learners=[]))
    game, keys, dtype = cfg.game.build(), rng.learner_keys(cfg.seed, 1), getattr(torch, cfg.dtype)
    state = sum(t.numel() * t.element_size() for role in ROLES
                for t in build_agent(one, role, game, keys, dtype).state().values())
    game_and_counters = 32 * 8
    per_learner = 2 * RECORD_BYTES * cfg.train.episodes + STATE_COPIES * state + game_and_counters
    return per_learner * cfg.learners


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
        self.stop_requested = False  # pause every learner at its next episode end
        self.abort_requested = False  # stop after the current chunk of ticks (TrainingInterrupted)
        self.callbacks: list = []  # called as cb(trainer, episode) when every learner has finished `episode`
        # The return logged is the pursuer's (eq. (37)) unless only the evader learns.
        self.return_sign = -1.0 if self.learning == ["evader"] else 1.0
        self.tick_function = Tick(self.game, self.agents, self.return_sign)
        self.engine = self._engine(done=0)
        for role in self.learning:
            self._begin_episodes(role, torch.ones(L, dtype=torch.bool, device=self.device))

    # ------------------------------------------------------------------ helpers
    def _engine(self, done: int) -> Engine:
        """The engine for the episodes left after ``done`` (its automatic compile decision weighs that work)."""
        left = max((self.cfg.train.stop_after or self.E) - done, 0) * self.game.max_steps  # ticks, at most
        return Engine(self.tick_function, self.L, self.cfg.train.chunk, self.cfg.train.compile, work_ticks=left)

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

        Returns bool ``(L,)`` masks: episodes that ended, ended by capture, learners that diverged.
        """
        start, eval_before = time.perf_counter(), self.eval_time
        compile_before = self.engine.compile_seconds
        if ticks is None:
            result = self.engine.run(self.tick_state(), self.running)  # updates the tensors in place
            ended, captured, bad = result.ended, result.captured, result.bad
        else:
            ended, captured, bad = self._eager_ticks(ticks)
        if bool(bad.any()):
            self._freeze(bad)
        if bool(ended.any()):
            self._end_episodes(ended & ~bad, captured)
        compiled = self.engine.compile_seconds - compile_before
        self.compile_time += compiled
        # evaluation and compile excluded: learning time is the time spent playing and learning
        self.learning_time += time.perf_counter() - start - (self.eval_time - eval_before) - compiled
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
        start = time.perf_counter()
        mask = slot["submitted"].cpu().numpy()
        # Besides the scores: each learner's capture times from every selection start (NaN: no capture) and its
        # own environment steps at the snapshot, and the training wall time so far (learning-speed curves).
        record = {"episode": r * self.cfg.eval.every, "learning_time_s": self.learning_time,
                  "steps": np.where(mask, slot["steps"].cpu().numpy(), -1).astype(float)}
        for role in self.learning:
            times = self.selection_times(role, slot["actor"][role])
            scores = selection_scores(self.game, times, role)
            record[f"{role}_times"] = np.where(mask[:, None], np.array(times, dtype=float), np.nan)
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

    def selection_times(self, role: str, controller: dict[str, Tensor]) -> list[list[float | None]]:
        """Capture times ``[L][S]`` of ``controller`` playing ``role`` against the classical opponent from the
        selection starts (``None``: no capture)."""
        return self.evaluate(role_policies={role: self.agents[role].policy(controller)},
                             positions=self.select_positions)

    def selection_scores(self, role: str, controller: dict[str, Tensor]) -> np.ndarray:
        """Mean capture time against the classical opponent on the selection starts (lower is better for the
        pursuer; the evader's score is its negative).  A game without capture counts as twice the time limit."""
        return selection_scores(self.game, self.selection_times(role, controller), role)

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
        played = r["lengths"].shape[1]  # the checkpoint's budget; a resumed run may have a larger one
        if played > self.E:
            raise ValueError(f"the checkpoint's records hold {played} episodes, more than this run's {self.E}")
        for name in ("capture_step", "returns", "td_abs", "lengths"):
            getattr(self, name)[:, :played] = r[name].numpy()
        for role, tables in r.get("agent_stats", {}).items():
            for k, v in tables.items():
                self.agent_stats[role][k] = np.full((self.L, self.E), np.nan)
                self.agent_stats[role][k][:, :played] = v.numpy()
        for role, tables in r.get("watched", {}).items():  # kept when the same learners are watched
            for k, v in tables.items():
                if v.shape[0] == len(self.watched):
                    self.watched_controllers[role][k] = np.full((v.shape[0], self.E, *v.shape[2:]), np.nan)
                    self.watched_controllers[role][k][:, :played] = v.numpy()
        # Learners that had finished the checkpoint's budget stopped at an episode end: with a larger budget they
        # start their next episode as soon as training resumes, as they would have without the stop.
        self.paused |= (self.episode == played + 1) & ~self.frozen & ~self.finished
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
        if self.cfg.train.compile is None:  # decide again, on the work that is left
            self.engine = self._engine(done=self.completed_episodes())


def _clone(state: dict[str, Tensor]) -> dict[str, Tensor]:
    return {k: v.clone() for k, v in state.items()}
