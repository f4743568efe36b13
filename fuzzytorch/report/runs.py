"""Reading a sweep: the runs (``results.json``), their checkpoints and trainers, and how they group."""

from __future__ import annotations

import functools
import json
import logging
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fuzzytorch.nn import TSK
from fuzzytorch.training.checkpoint import CheckpointError, read_checkpoint

log = logging.getLogger("fuzzytorch")


Start = tuple[float, float]


Pairing = tuple[str, str]  # (pursuer, evader), each "learned" or "classical"


PAPER_METHODS = ("classical", "qlearning", "dai", "qlfis")  # the paper's comparison (§6.3)


METHOD_ORDER = (*PAPER_METHODS, "qlfis_robust", "facl", "rgfacl", "ppo", "sac")  # how tables list methods


METHOD_LABELS = {"classical": "classical control strategy", "qlearning": "Q(λ)-learning only",
                 "dai": "Dai et al. [19]", "qlfis": "QLFIS (proposed)", "qlfis_robust": "QLFIS, robust preset (ours)",
                 "facl": "FACL", "rgfacl": "RGFACL (our reading)", "ppo": "PPO (Stable-Baselines3)",
                 "sac": "SAC (Stable-Baselines3)"}


EXPECTED_CASES = (1, 2, 3)


CLASSICAL: Pairing = ("classical", "classical")


PAIRING_LABELS = {("learned", "classical"): "learned P vs classical E", ("classical", "learned"):
                  "classical P vs learned E", ("learned", "learned"): "learned P vs learned E",
                  CLASSICAL: "classical P vs classical E"}


CONTROLLERS = ("final", "best")


def method_label(method: str) -> str:
    """The paper's name of a method (the config name for methods the paper does not have)."""
    return METHOD_LABELS.get(method, method)


def start_label(start: Start) -> str:
    return f"({start[0]:g}, {start[1]:g})"


@dataclass(eq=False)
class RunSummary:
    """One run directory of a sweep: its ``results.json`` and where its checkpoints are."""

    path: Path
    game: str
    case: int | None
    method: str
    seed: int
    learners: int
    episodes: int
    learning_time_s: float
    steps: int
    evaluation: list[dict]
    diverged: list[dict]
    status: str | None = None  # results.json's "status"; None: written before fuzzytorch recorded one
    completed_episodes: int | None = None

    @property
    def finished(self) -> bool:
        """Whether the run played its whole budget; a run without a status (an older results.json) is taken as
        finished, and :meth:`describe_status` says it was not recorded."""
        return self.status in ("finished", None)

    @property
    def has_best(self) -> bool:
        """Whether the run kept best controllers (periodic evaluation, ``eval.every > 0``): ``best`` rows, a
        ``best.pt``."""
        return any(r["controller"] == "best" and "learned" in (r["pursuer"], r["evader"]) for r in self.evaluation)

    def describe_status(self) -> str:
        """``finished``, or e.g. ``paused after 100 of 1000 episodes``."""
        if self.status is None:
            return "— (no status recorded)"
        if self.status == "finished":
            return "finished"
        return f"{self.status} after {self.completed_episodes} of {self.episodes} episodes"

    def checkpoint(self, kind: str) -> Path | None:
        """``last.pt`` (``kind="last"``) or ``best.pt`` (``"best"``), if the run wrote it."""
        path = self.path / f"{kind}.pt"
        return path if path.exists() else None

    @property
    def starts(self) -> list[Start]:
        """The evaluation starts, in the order of the results."""
        return [_start(r) for r in self.evaluation if (r["pursuer"], r["evader"]) == CLASSICAL]

    @property
    def classical(self) -> dict[Start, float | None]:
        """Capture time of the classical pair per start."""
        return {s: v[0] for s, v in self.times(CLASSICAL, "final").items()}

    @property
    def learned_roles(self) -> list[str]:
        """The roles that learned in this run (from its evaluation rows)."""
        pairings = {(r["pursuer"], r["evader"]) for r in self.evaluation}
        return [role for i, role in enumerate(("pursuer", "evader")) if any(p[i] == "learned" for p in pairings)]

    @property
    def diverged_learners(self) -> set[int]:
        return {int(d["learner"]) for d in self.diverged}

    def times(self, pairing: Pairing, controller: str) -> dict[Start, list[float | None]]:
        """Capture times per start (one per learner) of a pairing and controller; empty if the run has none."""
        return {_start(r): list(r["capture_time_s"]) for r in self.evaluation
                if (r["pursuer"], r["evader"]) == pairing and (r["controller"] == controller or pairing == CLASSICAL)}


def _start(row: dict) -> Start:
    x, y = row["evader_start"]
    return float(x), float(y)


def load_payload(path: Path) -> dict | None:
    """A checkpoint's content (config, trainer state), read safely (:func:`~fuzzytorch.training.read_checkpoint`)
    once per file version; None if it is missing or not a checkpoint (logged: the caller says what is missing)."""
    try:
        return _load_payload(str(path), path.stat().st_mtime_ns)
    except OSError as error:
        log.warning("%s: unreadable checkpoint (%s)", path, error)
    except CheckpointError as error:
        log.warning("%s", error)
    return None


@functools.lru_cache(maxsize=32)
def _load_payload(path: str, mtime_ns: int) -> dict:
    return read_checkpoint(path)


def _case_from(game: str, run_dir: Path) -> int | None:
    match = re.search(r"case(\d+)", game)
    if match:
        return int(match.group(1))
    payload = load_payload(run_dir / "last.pt") if (run_dir / "last.pt").exists() else None
    try:
        return int(payload["config"]["game"]["case"]) if payload else None
    except (KeyError, TypeError, ValueError):
        return None


def collect(sweep_dir: str | Path, problems: list[str] | None = None) -> list[RunSummary]:
    """Every run under ``sweep_dir`` (each directory holding a ``results.json``), sorted by path.

    Unreadable results are skipped and described in ``problems`` (if given).
    """
    runs = []
    for path in sorted(Path(sweep_dir).rglob("results.json")):
        try:
            data = json.loads(path.read_text())
            runs.append(RunSummary(
                path=path.parent, game=str(data["game"]), case=_case_from(str(data["game"]), path.parent),
                method=str(data["method"]), seed=int(data["seed"]), learners=int(data["learners"]),
                episodes=int(data["episodes"]), learning_time_s=float(data["learning_time_s"]),
                steps=int(data["steps"]), evaluation=list(data["evaluation"]), diverged=list(data.get("diverged", [])),
                status=data.get("status"), completed_episodes=data.get("completed_episodes"),
            ))
        except (OSError, ValueError, KeyError, TypeError) as error:
            message = f"{path}: unreadable results ({type(error).__name__}: {error})"
            log.warning(message)
            if problems is not None:
                problems.append(message)
    return runs


def select(runs: Sequence[RunSummary], case: int | None = None, method: str | None = None) -> list[RunSummary]:
    """The runs of a case and/or a method."""
    return [r for r in runs if (case is None or r.case == case) and (method is None or r.method == method)]


def methods_in(runs: Sequence[RunSummary]) -> list[str]:
    """The methods present, in the paper's order (others after, alphabetically)."""
    present = {r.method for r in runs}
    return [m for m in METHOD_ORDER if m in present] + sorted(present - set(METHOD_ORDER))


def pooled(runs: Sequence[RunSummary], pairing: Pairing, controller: str) -> dict[Start, list[float | None]]:
    """Capture times per start with the learners of every run put together (run order, then learner order).

    Only finished runs pool: a paused, interrupted or diverged run raises ``ValueError`` (its learners did not play
    the budget the others played)."""
    unfinished = [f"{r.path} ({r.describe_status()})" for r in runs if not r.finished]
    if unfinished:
        raise ValueError(f"only finished runs can be pooled; not finished: {', '.join(unfinished)}")
    out: dict[Start, list[float | None]] = {}
    for run in runs:
        for start, values in run.times(pairing, controller).items():
            out.setdefault(start, []).extend(values)
    return out


def classical_times(runs: Sequence[RunSummary], case: int) -> dict[Start, float | None]:
    """The classical pair's capture times for a case (every run evaluates them; the first run that has them)."""
    for run in select(runs, case):
        if run.classical:
            return run.classical
    return {}


def missing_pieces(runs: Sequence[RunSummary]) -> list[str]:
    """The paper's (case, method) combinations that the sweep does not have."""
    have = {(r.case, r.method) for r in runs}
    return [f"case {c} / {method_label(m)} (`game=case{c} method={m}`)" for c in EXPECTED_CASES for m in PAPER_METHODS
            if (c, m) not in have]


def roles_of(group: Sequence[RunSummary]) -> list[str]:
    roles = {role for run in group for role in run.learned_roles}
    return [role for role in ("pursuer", "evader") if role in roles]


class Checkpoints:
    """Loads each run's trainers once (``best``: the best controllers, ``last``: the final ones) and records what
    could not be loaded in :attr:`problems`."""

    def __init__(self) -> None:
        self._trainers: dict[tuple[Path, str], Any] = {}
        self.problems: list[str] = []

    def trainer(self, run: RunSummary, kind: str) -> Any:
        """The run's trainer from ``<kind>.pt``, or None (missing or unreadable: noted in :attr:`problems`)."""
        key = (run.path, kind)
        if key not in self._trainers:
            self._trainers[key] = self._load(run, kind)
        return self._trainers[key]

    def _load(self, run: RunSummary, kind: str) -> Any:
        from fuzzytorch.training import load_trainer

        path = run.checkpoint(kind)
        if path is None:
            self.problems.append(f"{run.path}: no `{kind}.pt`")
            return None
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return load_trainer(path)
        except CheckpointError as error:  # missing, damaged, crafted, or of another version: it says which
            self.problems.append(str(error))
            return None
        except Exception as error:  # e.g. a method this checkout does not know
            self.problems.append(f"{path}: not loadable here ({type(error).__name__}: {error})")
            return None


def fuzzy_actor(trainer: Any, role: str) -> TSK | None:
    """The role's actor if it is a fuzzy system (QLFIS, Dai et al.); None for tabular or classical agents."""
    actor = getattr(trainer.agents[role], "actor", None)
    return actor if isinstance(actor, TSK) else None


def initial_actor(trainer: Any, role: str) -> TSK | None:
    """The role's actor before learning, rebuilt from the run's config (the method's initial sets)."""
    from fuzzytorch.training import Trainer

    return fuzzy_actor(Trainer(trainer.cfg), role)
