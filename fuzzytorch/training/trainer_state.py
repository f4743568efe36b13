"""A trainer's whole state as a dict of tensors and plain values (what a checkpoint holds), and back.

:class:`~fuzzytorch.training.loop.Trainer.state_dict` and ``load_state_dict`` are these two functions; they read
and write the trainer's attributes (``self``) and resume it exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class Divergence:
    """A learner whose parameters or TD error became non-finite: when, in which role, which parameters."""

    learner: int
    episode: int
    role: str
    parameters: list[str]

    def as_dict(self) -> dict:
        return {"learner": self.learner, "episode": self.episode, "role": self.role, "parameters": self.parameters}


def trainer_state_dict(self) -> dict:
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


def load_trainer_state(self, state: dict) -> None:
    """Put a :func:`trainer_state_dict` back into ``self`` (a trainer of the same configuration)."""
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
    self.last_good = {role: _as_agent_state(self.agents[role], good) for role, good in state["last_good"].items()}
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


def _as_agent_state(agent, good: dict) -> dict:
    """A learner's last finite state as the agent holds its state now: a state an older version wrote (a dense
    Q(λ) trace, no cells) goes through the agent's own reading of it (its ``load_state_dict``), as the agent's
    state does."""
    if set(good) == set(agent.state()):
        return good
    current = {k: v.clone() for k, v in agent.state_dict().items()}
    agent.load_state_dict(dict(good))
    converted = {k: v.clone() for k, v in agent.state().items()}
    agent.load_state_dict(current)
    return converted
