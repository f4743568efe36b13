"""Reading a sweep: the runs (``results.json``), their checkpoints and trainers, and how they group."""

from __future__ import annotations

import functools
import json
import logging
import math
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fuzzytorch.nn import TSK
from fuzzytorch.training.bounds import MAX_LEARNERS
from fuzzytorch.training.checkpoint import CheckpointError, read_checkpoint
from fuzzytorch.training.results import STATUSES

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


def load_payload(path: Path, problems: list[str] | None = None) -> dict | None:
    """A checkpoint's content (config, trainer state), read safely (:func:`~fuzzytorch.training.read_checkpoint`)
    once per file version; None if it is missing or not a checkpoint (logged, and added to ``problems`` if given:
    the caller says what is missing)."""
    try:
        return _load_payload(str(path), path.stat().st_mtime_ns)
    except OSError as error:
        message = f"{path}: unreadable checkpoint ({error})"
    except CheckpointError as error:
        message = str(error)
    log.warning("%s", message)
    if problems is not None:
        problems.append(message)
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

    A results file that cannot be read, or whose values are not what a run writes (:func:`parse_results`), is
    skipped and described in ``problems`` (if given); the other runs are returned.
    """
    runs = []
    for path in sorted(Path(sweep_dir).rglob("results.json")):
        try:
            runs.append(parse_results(json.loads(path.read_text()), path.parent))
        except (OSError, ValueError, KeyError, TypeError) as error:
            message = f"{path}: unreadable results ({type(error).__name__}: {error})"
            log.warning(message)
            if problems is not None:
                problems.append(message)
    return runs


_UNSET = object()


def parse_results(data: Any, run_dir: Path) -> RunSummary:
    """The :class:`RunSummary` of a ``results.json``'s content; a value no run writes (a string for a number, a
    count out of range, a capture time that is not a number of seconds, a row of the wrong length) raises
    ``ValueError`` naming the key."""
    if not isinstance(data, dict):
        raise ValueError(f"not a JSON object ({type(data).__name__})")

    def integer(key: str, low: int, high: int | None = None, value: Any = _UNSET) -> int:
        value = data[key] if value is _UNSET else value
        if isinstance(value, bool) or not isinstance(value, int) or value < low or (high is not None and value > high):
            raise ValueError(f"{key} must be an integer in [{low}, {high if high is not None else 'inf'}], "
                             f"got {value!r}")
        return value

    def seconds(key: str, value: Any) -> float | None:
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise ValueError(f"{key} must be a finite number of seconds >= 0 (or null), got {value!r}")
        return float(value)

    learners = integer("learners", 1, MAX_LEARNERS)
    status = data.get("status")
    if status not in (None, *STATUSES):
        raise ValueError(f"status must be one of {list(STATUSES)}, got {status!r}")
    completed = data.get("completed_episodes")
    if not isinstance(data["evaluation"], list) or not isinstance(data.get("diverged", []), list):
        raise ValueError("evaluation and diverged must be lists")
    for row in data["evaluation"]:
        if not isinstance(row, dict):
            raise ValueError(f"an evaluation row must be an object, got {row!r}")
        start = row["evader_start"]
        if (not isinstance(start, list) or len(start) != 2
                or not all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
                           for c in start)):
            raise ValueError(f"evaluation.evader_start must be [x, y] in metres, got {start!r}")
        pairing = (row["pursuer"], row["evader"])
        if not set(pairing) <= {"learned", "classical"} or row["controller"] not in CONTROLLERS:
            raise ValueError(f"evaluation row of an unknown pairing or controller: {pairing}, {row['controller']!r}")
        times = row["capture_time_s"]
        if not isinstance(times, list) or len(times) != (1 if pairing == CLASSICAL else learners):
            raise ValueError(f"evaluation.capture_time_s must hold one value per learner ({learners}), got "
                             f"{times!r}"[:200])
        for value in times:
            seconds("evaluation.capture_time_s", value)
    for entry in data.get("diverged", []):
        if not isinstance(entry, dict):
            raise ValueError(f"a diverged entry must be an object, got {entry!r}")
        integer("diverged.learner", 0, learners - 1, entry["learner"])
    game = str(data["game"])
    return RunSummary(
        path=run_dir, game=game, case=_case_from(game, run_dir), method=str(data["method"]),
        seed=integer("seed", 0), learners=learners, episodes=integer("episodes", 0),
        learning_time_s=seconds("learning_time_s", data["learning_time_s"]) or 0.0, steps=integer("steps", 0),
        evaluation=list(data["evaluation"]), diverged=list(data.get("diverged", [])), status=status,
        completed_episodes=None if completed is None else integer("completed_episodes", 0, value=completed),
    )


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
