"""Tables and figures of a sweep: the paper's Tables I–VII and Figs. 6–13, ours beside the paper's.

``python -m fuzzytorch.report <sweep dir> [--out DIR]`` reads every ``results.json`` under the sweep directory (a
Hydra multirun such as ``multirun/<date>/<time>/``, or any tree of run directories), with the runs' checkpoints
(``last.pt``, ``best.pt``) and TensorBoard logs, and writes ``report.md`` and its PNG figures (by default into
``<sweep dir>/report``).  What the sweep lacks (a case, a method, a checkpoint) is listed, never fatal.

Runs of the same game and method (e.g. several seeds) are pooled: their learners are counted together.

Definitions (also written at the end of the report):

- **Median over learners** counts a game without capture as slower than any capture, so a cell reads "no capture"
  when at least half the learners failed; the ``[min–max]`` range is over the learners that captured, and the
  number of failures is given beside it.
- **Median learner** (decision tables, membership functions, paths): the learners of a role are ranked by their
  best controller against the classical opponent over the evaluation starts — for the pursuer, fewest games
  without capture first, then the lowest mean capture time; for the evader the reverse — and the median learner
  is the one at position ⌊(n − 1) / 2⌋ of that ranking (the lower median).  Diverged learners are left out.
  Where both players learn (case 3), figures of a whole game use the pursuer's median learner.
- **Within 5 % of classical**: a learned pursuer counts if its capture time is ≤ 1.05 × the classical one at every
  evaluation start; a learned evader counts if the classical pursuer needs ≥ 0.95 × the classical time (or never
  catches it) at every start.  Starts where the classical pair itself ends without capture impose no condition.
- **Path distance** (case 3): for one car, the mean over the time steps t = 0, T, …, N·T of the Euclidean distance
  between its position in the learned game and its position in the classical game from the same start, where N is
  the length of the longer of the two games and a game that ended holds its final position.
"""

from __future__ import annotations

import argparse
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

import numpy as np
import torch

from fuzzytorch import paper
from fuzzytorch.games import capture_times, classical_policies
from fuzzytorch.nn import TSK
from fuzzytorch.training.stats import format_times

log = logging.getLogger("fuzzytorch")

Start = tuple[float, float]
Pairing = tuple[str, str]  # (pursuer, evader), each "learned" or "classical"

# ---------------------------------------------------------------------------------------------- the paper's values
METHOD_ORDER = ("classical", "qlearning", "dai", "qlfis")
METHOD_LABELS = {"classical": "classical control strategy", "qlearning": "Q(λ)-learning only",
                 "dai": "Dai et al. [19]", "qlfis": "QLFIS (proposed)"}
EXPECTED_CASES = (1, 2, 3)

CLASSICAL: Pairing = ("classical", "classical")
PAIRING_LABELS = {("learned", "classical"): "learned P vs classical E", ("classical", "learned"):
                  "classical P vs learned E", ("learned", "learned"): "learned P vs learned E",
                  CLASSICAL: "classical P vs classical E"}
CONTROLLERS = ("final", "best")


def method_label(method: str) -> str:
    """The paper's name of a method (the config name for methods the paper does not have)."""
    return METHOD_LABELS.get(method, method)


def _start_label(start: Start) -> str:
    return f"({start[0]:g}, {start[1]:g})"


# ---------------------------------------------------------------------------------------------------- the runs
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
    """A checkpoint's raw content (config, trainer state), read once per file version; None if unreadable."""
    try:
        return _load_payload(str(path), path.stat().st_mtime_ns)
    except Exception as error:  # a missing, truncated or foreign file: the caller says what is missing
        log.warning("%s: unreadable checkpoint (%s)", path, error)
        return None


@functools.lru_cache(maxsize=32)
def _load_payload(path: str, mtime_ns: int) -> dict:
    return torch.load(path, map_location="cpu", weights_only=True)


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


def _methods_with_paper(runs: Sequence[RunSummary]) -> list[str]:
    """The paper's compared methods, then any other learned method of the sweep."""
    return [*METHOD_ORDER[1:], *(m for m in methods_in(runs) if m not in METHOD_ORDER)]


def pooled(runs: Sequence[RunSummary], pairing: Pairing, controller: str) -> dict[Start, list[float | None]]:
    """Capture times per start with the learners of every run put together (run order, then learner order)."""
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
    return [f"case {c} / {method_label(m)} (`game=case{c} method={m}`)" for c in EXPECTED_CASES for m in METHOD_ORDER
            if (c, m) not in have]


# ---------------------------------------------------------------------------------------------------- statistics
def _markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


# -------------------------------------------------------------------------------------------- capture-time tables
def table_capture_times(runs: Sequence[RunSummary], case: int) -> str:
    """Table II (case 1) or IV (case 2): capture time per evaluation start and method, ours beside the paper's.

    Our rows are ``median [min–max]`` over learners, for the final and the best controllers; the last columns
    count the games without capture and give the learning time (ours: every learner of a run at once).
    """
    runs = select(runs, case)
    classical = classical_times(runs, case)
    ref = paper.CAPTURE_TIMES.get(case, {})
    starts = list(classical) or list(ref.get("classical", {}))
    header = ["method", "controller", *(_start_label(s) for s in starts), "no capture", "learning time (s)"]
    rows = []
    if classical:
        values = [[classical[s]] for s in starts]
        misses = sum(v[0] is None for v in values)
        rows.append([method_label("classical"), "ours", *(format_times(v) for v in values), f"{misses}/{len(starts)}",
                     "—"])
    if "classical" in ref:
        rows.append([method_label("classical"), "paper", *_paper_cells(ref["classical"], starts), "", "—"])
    for method in _methods_with_paper(runs):
        group = select(runs, method=method)
        label = method_label(method)
        if not group:
            rows.append([label, "ours", *("not in this sweep" for _ in starts), "", ""])
        for controller in CONTROLLERS if group else ():
            times = pooled(group, ("learned", "classical"), controller)
            if not times:
                continue
            values = [times.get(s, []) for s in starts]
            misses = sum(v is None for vs in values for v in vs)
            total = sum(len(vs) for vs in values)
            rows.append([label, f"ours, {controller}", *(format_times(v) for v in values), f"{misses}/{total}",
                         _learning_time_cell(group)])
        if method in ref:
            rows.append([label, "paper", *_paper_cells(ref[method], starts), "",
                         f"{paper.LEARNING_TIMES[case][method]:.1f}"])
    return _markdown_table(header, rows)


def _paper_cells(values: dict[Start, float], starts: Sequence[Start]) -> list[str]:
    return [f"{values[s]:.1f}" if s in values else "—" for s in starts]


def _learning_time_cell(group: Sequence[RunSummary]) -> str:
    seconds = float(np.mean([r.learning_time_s for r in group]))
    learners = "+".join(str(r.learners) for r in group)
    return f"{seconds:.1f} (L = {learners})"


def table_case3_capture_times(runs: Sequence[RunSummary]) -> str:
    """Case 3: capture times of every pairing (learned P vs classical E, classical P vs learned E, learned vs
    learned) per method and controller, beside the classical pair."""
    runs = select(runs, 3)
    classical = classical_times(runs, 3)
    starts = list(classical)
    header = ["method", "game", "controller", *(_start_label(s) for s in starts), "no capture"]
    rows = [[method_label("classical"), PAIRING_LABELS[CLASSICAL], "—", *(format_times([classical[s]]) for s in starts),
             f"{sum(v is None for v in classical.values())}/{len(starts)}"]]
    for method in methods_in(runs):
        group = select(runs, method=method)
        for pairing in (("learned", "classical"), ("classical", "learned"), ("learned", "learned")):
            for controller in CONTROLLERS:
                times = pooled(group, pairing, controller)
                if not times:
                    continue
                values = [times.get(s, []) for s in starts]
                misses = sum(v is None for vs in values for v in vs)
                rows.append([method_label(method), PAIRING_LABELS[pairing], controller,
                             *(format_times(v) for v in values), f"{misses}/{sum(len(vs) for vs in values)}"])
    return _markdown_table(header, rows)


# ---------------------------------------------------------------------------------------- within 5 % of classical
def share_within_classical(runs: Sequence[RunSummary], role: str, controller: str,
                           tolerance: float = 0.05) -> tuple[int, int]:
    """``(k, n)``: of ``n`` learners (diverged ones included, as failures), ``k`` are within ``tolerance`` of the
    classical strategy at every evaluation start (definition in the module docstring)."""
    pairing = ("learned", "classical") if role == "pursuer" else ("classical", "learned")
    good = total = 0
    for run in runs:
        times, classical = run.times(pairing, controller), run.classical
        if not times:
            continue
        for k in range(run.learners):
            ok = True
            for start, values in times.items():
                reference, value = classical.get(start), values[k]
                if reference is None:
                    continue
                if role == "pursuer":
                    ok &= value is not None and value <= (1 + tolerance) * reference
                else:
                    ok &= value is None or value >= (1 - tolerance) * reference
            good += bool(ok)
            total += 1
    return good, total


def table_within_classical(runs: Sequence[RunSummary], tolerance: float = 0.05) -> str:
    """Share of learners within ``tolerance`` of the classical strategy, per game, method and learned role."""
    rows = []
    for case in sorted({r.case for r in runs if r.case is not None}):
        for method in methods_in(select(runs, case)):
            group = select(runs, case, method)
            for role in _roles(group):
                cells = []
                for controller in CONTROLLERS:
                    k, n = share_within_classical(group, role, controller, tolerance)
                    cells.append(f"{k}/{n} ({100 * k / n:.0f} %)" if n else "—")
                rows.append([f"case {case}", method_label(method), role, *cells])
    if not rows:
        return "_No learned controllers in this sweep._"
    return _markdown_table(["game", "method", "learned role", "final", "best"], rows)


def _roles(group: Sequence[RunSummary]) -> list[str]:
    roles = {role for run in group for role in run.learned_roles}
    return [role for role in ("pursuer", "evader") if role in roles]


# ------------------------------------------------------------------------------------------------ learning time
def evaluation_seconds(run: RunSummary) -> float | None:
    """Time the run spent in the periodic greedy evaluations that keep the best controller (from ``last.pt``)."""
    path = run.checkpoint("last")
    payload = load_payload(path) if path is not None else None
    try:
        return float(payload["trainer"]["time"]["eval"])
    except (KeyError, TypeError):
        return None


def table_learning_time(runs: Sequence[RunSummary]) -> str:
    """Table VII (and the learning-time columns of Tables II and IV): ours against the paper's, per case and method.

    Ours is the wall time of one process training all ``L`` learners of a run at once, without the periodic
    greedy evaluations (``learning_time_s`` of ``results.json``; their time is given apart); ``÷ L`` is that time
    shared out per learner (not the time a lone learner would take).
    """
    header = ["game", "method", "runs", "learners", "episodes", "ours, all learners (s)", "ours ÷ L (s)",
              "of which evaluations (s)", "steps/s", "paper (s)", "paper table"]
    rows = []
    cases = sorted({r.case for r in runs if r.case is not None} | set(EXPECTED_CASES))
    for case in cases:
        times = paper.LEARNING_TIMES.get(case, {})
        methods = [m for m in methods_in(select(runs, case)) if m != "classical"]
        for method in [m for m in METHOD_ORDER[1:] if m not in methods and m in times] + methods:
            group = select(runs, case, method)
            reference = [f"{times[method]:.1f}" if method in times else "—",
                         paper.LEARNING_TABLE.get(case, "—") if method in times else "—"]
            if not group:
                rows.append([f"case {case}", method_label(method), "0", "—", "—", "not in this sweep", "—", "—", "—",
                             *reference])
                continue
            seconds = sum(r.learning_time_s for r in group)
            learners = sum(r.learners for r in group)
            steps = sum(r.steps for r in group)
            episodes = sorted({r.episodes for r in group})
            evaluations = [evaluation_seconds(r) for r in group]
            evaluation = f"{np.mean(evaluations):.1f}" if None not in evaluations else "—"
            rows.append([f"case {case}", method_label(method), str(len(group)), str(learners),
                         "/".join(map(str, episodes)), f"{seconds / len(group):.1f}", f"{seconds / learners:.2f}",
                         evaluation, f"{steps / seconds:,.0f}" if seconds > 0 else "—", *reference])
    return _markdown_table(header, rows)


# ------------------------------------------------------------------------------------------------ median learner
@dataclass(frozen=True)
class LearnerRef:
    """Learner ``index`` of ``run``."""

    run: RunSummary
    index: int


def learner_ranking(runs: Sequence[RunSummary], role: str, controller: str = "best") -> list[LearnerRef]:
    """The learners of ``role``, best first (the ranking of the module docstring; diverged learners left out)."""
    pairing = ("learned", "classical") if role == "pursuer" else ("classical", "learned")
    keyed = []
    for run in runs:
        times = run.times(pairing, controller) or run.times(pairing, "final")
        if not times:
            continue
        for k in range(run.learners):
            if k in run.diverged_learners:
                continue
            values = [v[k] for v in times.values()]
            captured = [v for v in values if v is not None]
            misses = len(values) - len(captured)
            mean = float(np.mean(captured)) if captured else math.inf
            key = (misses, mean) if role == "pursuer" else (-misses, -mean)
            keyed.append((key, len(keyed), LearnerRef(run, k)))
    return [ref for _, _, ref in sorted(keyed, key=lambda item: item[:2])]


def median_learner(runs: Sequence[RunSummary], role: str, controller: str = "best") -> LearnerRef | None:
    """The learner at position ⌊(n − 1) / 2⌋ of :func:`learner_ranking` (None if there is none)."""
    ranking = learner_ranking(runs, role, controller)
    return ranking[(len(ranking) - 1) // 2] if ranking else None


# --------------------------------------------------------------------------------------------------- checkpoints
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


# ---------------------------------------------------------------------------------------------- decision tables
def table_decision(best: TSK, final: TSK | None, learner: int, paper: list[list[float]] | None = None) -> str:
    """A learner's decision table (best controller, final controller) beside the paper's, in Table I's layout."""
    tables = [("best", best.decision_table(learner))]
    if final is not None:
        tables.append(("final", final.decision_table(learner)))
    first = tables[0][1]
    if first.order != 0 or len(first.input_names) != 2:
        return "\n\n".join(f"**{name}**\n\n{table.to_markdown()}" for name, table in tables)
    row_labels, col_labels = first.mf_labels
    if paper is not None and np.shape(paper) != tuple(first.values.shape):
        paper = None
    header = [f"{first.input_names[0]} \\ {first.input_names[1]}"]
    header += [f"{c} ({name})" for name, _ in tables for c in col_labels]
    header += [f"{c} (paper)" for c in col_labels] if paper is not None else []
    rows = []
    for i, label in enumerate(row_labels):
        cells = [f"{v:.4f}" for _, table in tables for v in table.values[i].tolist()]
        cells += [f"{v:.4f}" for v in paper[i]] if paper is not None else []
        rows.append([label, *cells])
    return _markdown_table(header, rows)


# ------------------------------------------------------------------------------------------------------ the games
def play(trainer: Any, pairing: Pairing, starts: Sequence[Start]) -> tuple[list, Any]:
    """Play every learner's greedy controllers (its current actors) from ``starts``: ``(times [L][S], Paths)``.

    For the classical pair the batch has no learner dimension (``[S]`` and paths ``(S, n + 1, 2)``).
    """
    game = trainer.game
    pursuer, evader = classical_policies(game)
    if pairing[0] == "learned":
        pursuer = trainer.agents["pursuer"].policy()
    if pairing[1] == "learned":
        evader = trainer.agents["evader"].policy()
    positions = torch.tensor(starts, dtype=trainer.dtype, device=trainer.device)
    learners = None if pairing == CLASSICAL else trainer.L
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny tensors: threads cost more than they give (3-4x here)
    try:
        return capture_times(game, pursuer, evader, positions, return_paths=True, learners=learners)
    finally:
        torch.set_num_threads(threads)


def game_steps(times: Any, max_steps: int, time_step: float) -> np.ndarray:
    """Steps each game lasted: its capture time / T, or ``max_steps`` without capture (same nesting as ``times``)."""
    return np.vectorize(lambda t: max_steps if t is None or np.isnan(t) else round(t / time_step), otypes=[int])(
        np.array(times, dtype=float))


def mean_path_distance(learned: torch.Tensor | np.ndarray, classical: torch.Tensor | np.ndarray, learned_steps: int,
                       classical_steps: int) -> float:
    """Mean over t = 0 … N of ‖learned[t] − classical[t]‖, N the longer game, each ``(≥ steps + 1, 2)`` path held at
    its final position after its game ended."""
    a = np.asarray(learned, dtype=float)[: learned_steps + 1]
    b = np.asarray(classical, dtype=float)[: classical_steps + 1]
    n = max(len(a), len(b))
    a = np.concatenate([a, np.repeat(a[-1:], n - len(a), axis=0)])
    b = np.concatenate([b, np.repeat(b[-1:], n - len(b), axis=0)])
    return float(np.linalg.norm(a - b, axis=-1).mean())


def path_distances(trainer: Any, pairing: Pairing, starts: Sequence[Start]) -> dict[str, np.ndarray]:
    """For each learned car of ``pairing``, the distance ``(L, S)`` between its path and the classical path."""
    game = trainer.game
    times, paths = play(trainer, pairing, starts)
    classical_times_, classical_paths = play(trainer, CLASSICAL, starts)
    steps = game_steps(times, game.max_steps, game.time_step)
    classical_steps = game_steps(classical_times_, game.max_steps, game.time_step)
    out = {}
    for i, car in enumerate(("pursuer", "evader")):
        if pairing[i] != "learned":
            continue
        learned, reference = getattr(paths, car).cpu(), getattr(classical_paths, car).cpu()
        out[car] = np.array([[mean_path_distance(learned[k, s], reference[s], steps[k, s], classical_steps[s])
                              for s in range(len(starts))] for k in range(trainer.L)])
    return out


def table_path_distances(entries: Sequence[tuple[str, str, str, str, dict[Start, list[float]]]]) -> str:
    """Rows ``(method, game, car, controller, distances per start over learners)`` as a Markdown table."""
    starts = list(entries[0][4]) if entries else []
    header = ["method", "game", "car", "controller", *(_start_label(s) for s in starts), "mean over starts"]
    rows = []
    for method, pairing, car, controller, values in entries:
        cells = [_format_distance(values.get(s, [])) for s in starts]
        per_learner = np.mean([values[s] for s in starts], axis=0) if starts else []
        rows.append([method, pairing, car, controller, *cells, _format_distance(list(per_learner))])
    return _markdown_table(header, rows)


def _format_distance(values: Sequence[float]) -> str:
    if len(values) == 0:
        return "—"
    if len(values) == 1:
        return f"{values[0]:.2f}"
    return f"{np.median(values):.2f} [{min(values):.2f}–{max(values):.2f}]"


# ------------------------------------------------------------------------------------------------------- figures
def _figure(nrows: int, ncols: int, width: float, height: float) -> tuple[Any, np.ndarray]:
    from matplotlib.figure import Figure  # no pyplot: nothing global changes, figures are freed with their object

    fig = Figure(figsize=(width * ncols, height * nrows))
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def figure_memberships(trained: TSK, initial: TSK | None, learner: int, title: str, path: Path,
                       final: TSK | None = None) -> Path:
    """Membership functions of every input before learning (dashed), of the best controller (solid) and, where it
    differs, of the final one (dotted): the paper's Figs. 6, 7, 9, 10."""
    from fuzzytorch.plotting import plot_memberships

    fig, axes = _figure(1, trained.in_features, 4.5, 3.4)
    layers = [(initial, "initial ", "--"), (trained, "best ", "-")]
    if final is not None and not _same_sets(final, trained, learner):
        layers.append((final, "final ", ":"))
    for tsk, prefix, style in layers:
        if tsk is None:
            continue
        for ax in axes[0]:
            ax.set_prop_cycle(None)  # the same colour for a set in every layer
        plot_memberships(tsk, learner, axes=axes[0], label_prefix=prefix, style=style)
    for ax in axes[0]:
        ax.set_ylim(0, 1.5)  # room for the legend above the sets
        ax.legend(fontsize="x-small", ncol=len(layers), loc="upper center")
    fig.suptitle(title, fontsize="medium")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path


def _same_sets(a: TSK, b: TSK, learner: int) -> bool:
    pick = (lambda t: t[learner]) if a.learners is not None else (lambda t: t)
    return bool(torch.equal(pick(a.antecedent.centers), pick(b.antecedent.centers))
                and torch.equal(pick(a.antecedent.sigmas), pick(b.antecedent.sigmas)))


def figure_paths(learned: Any, classical: Any, learned_steps: np.ndarray, classical_steps: np.ndarray,
                 starts: Sequence[Start], title: str, path: Path) -> Path:
    """Paths of both cars from each start: the learned game solid, the classical game dotted (Figs. 8, 11–13).

    ``learned``/``classical``: :class:`fuzzytorch.games.Paths` of one learner, ``(S, n + 1, 2)`` each.
    """
    ncols = min(len(starts), 2)
    nrows = math.ceil(len(starts) / ncols)
    fig, axes = _figure(nrows, ncols, 4.2, 4.0)
    colours = {"pursuer": "tab:blue", "evader": "tab:red"}
    for s, start in enumerate(starts):
        ax = axes.flat[s]
        for paths, steps, style, name in ((learned, learned_steps, "-", "learned"),
                                          (classical, classical_steps, ":", "classical")):
            for car in ("pursuer", "evader"):
                xy = getattr(paths, car)[s, : int(steps[s]) + 1].cpu().numpy()
                ax.plot(xy[:, 0], xy[:, 1], style, color=colours[car], label=f"{car} ({name})", linewidth=1.4)
                ax.plot(*xy[0], "o" if car == "pursuer" else "+", color=colours[car], markersize=6)
        ax.set_title(f"evader start {_start_label(start)}", fontsize="small")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    for ax in axes.flat[len(starts):]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize="x-small")
    fig.suptitle(title, fontsize="medium")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path


@dataclass
class Curves:
    """Per-learner learning curves ``(L, E)``, smoothed over ``window`` episodes (NaN where not played)."""

    capture_time: np.ndarray
    capture_rate: np.ndarray
    window: int
    source: str  # "checkpoint" (per learner) or "tensorboard" (the logged medians only)


def smooth_records(capture_step: np.ndarray, lengths: np.ndarray, time_step: float, window: int) -> Curves:
    """Trailing means over ``window`` episodes of each learner's capture time (captured episodes only) and capture
    rate (episodes played), from the trainer's records (``capture_step``: −1 without capture; ``lengths``: 0 for
    an episode not played)."""
    played = lengths > 0
    captured = (capture_step >= 0) & played
    time = np.where(captured, capture_step * time_step, 0.0)

    def trailing(x: np.ndarray) -> np.ndarray:
        c = np.cumsum(x, axis=1, dtype=float)
        c[:, window:] = c[:, window:] - c[:, :-window]
        return c

    n_played, n_captured = trailing(played), trailing(captured)
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(n_played > 0, n_captured / n_played, np.nan)
        mean_time = np.where(n_captured > 0, trailing(time) / n_captured, np.nan)
    rate[~played] = np.nan
    mean_time[~played] = np.nan
    return Curves(mean_time, rate, window, "checkpoint")


def learning_curves(run: RunSummary, window: int | None = None) -> Curves | None:
    """The run's curves from ``last.pt`` (every learner), else from TensorBoard (medians), else None."""
    window = window or max(1, run.episodes // 50)
    path = run.checkpoint("last")
    payload = load_payload(path) if path is not None else None
    try:
        records = payload["trainer"]["records"]
        return smooth_records(records["capture_step"].numpy(), records["lengths"].numpy(),
                              float(payload["config"]["game"]["time_step"]), window)
    except (KeyError, TypeError):  # no checkpoint, or one without records: fall back on TensorBoard
        return _tensorboard_curves(run, window)


def _tensorboard_curves(run: RunSummary, window: int) -> Curves | None:
    log_dir = run.path / "tensorboard"
    if not log_dir.exists():
        return None
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(log_dir))
    events.Reload()
    tags = set(events.Tags().get("scalars", []))
    series = {}
    for tag in ("charts/capture_time", "charts/capture_rate"):
        values = np.full(run.episodes, np.nan)
        for event in events.Scalars(tag) if tag in tags else []:
            if 1 <= event.step <= run.episodes:
                values[event.step - 1] = event.value
        series[tag] = values[None]
    if not np.isfinite(series["charts/capture_rate"]).any():
        return None
    return Curves(series["charts/capture_time"], series["charts/capture_rate"], 1, "tensorboard")


def pool_curves(curves: Sequence[Curves]) -> Curves:
    """The learners of several runs' curves together (padded with NaN to the longest run)."""
    episodes = max(c.capture_rate.shape[1] for c in curves)

    def pad(x: np.ndarray) -> np.ndarray:
        return np.pad(x, ((0, 0), (0, episodes - x.shape[1])), constant_values=np.nan)

    return Curves(np.concatenate([pad(c.capture_time) for c in curves]),
                  np.concatenate([pad(c.capture_rate) for c in curves]), max(c.window for c in curves),
                  "checkpoint" if all(c.source == "checkpoint" for c in curves) else "tensorboard")


def curve_bands(values: np.ndarray) -> dict[str, np.ndarray]:
    """Per episode over learners: min, 25 %, median, 75 %, max (NaN where no learner has a value)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN episodes
        q = np.nanpercentile(values, [0, 25, 50, 75, 100], axis=0)
    return dict(zip(("min", "q25", "median", "q75", "max"), q, strict=True))


def figure_learning_curves(curves: dict[str, Curves], title: str, path: Path) -> Path:
    """Capture time and capture rate per episode, one colour per method: the median over learners, the
    inter-quartile band (dark) and the min–max band (light)."""
    fig, axes = _figure(1, 2, 5.2, 3.6)
    for i, (method, c) in enumerate(curves.items()):
        colour = f"C{i}"
        episodes = np.arange(1, c.capture_rate.shape[1] + 1)
        for ax, values in zip(axes[0], (c.capture_time, c.capture_rate), strict=True):
            b = curve_bands(values)
            ax.plot(episodes, b["median"], color=colour, label=f"{method_label(method)} (L = {len(values)})")
            if len(values) > 1:
                ax.fill_between(episodes, b["q25"], b["q75"], color=colour, alpha=0.3, linewidth=0)
                ax.fill_between(episodes, b["min"], b["max"], color=colour, alpha=0.1, linewidth=0)
    window = max(c.window for c in curves.values())
    axes[0, 0].set_ylabel(f"capture time (s), mean of {window} episode(s)")
    axes[0, 1].set_ylabel(f"capture rate, over {window} episode(s)")
    axes[0, 1].set_ylim(-0.02, 1.02)
    for ax in axes[0]:
        ax.set_xlabel("episode")
        ax.legend(fontsize="x-small")
    fig.suptitle(title, fontsize="medium")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    return path


# -------------------------------------------------------------------------------------------------------- report
class _Report:
    """Builds the report's sections in order; each ``section_*`` returns Markdown and writes its figures."""

    def __init__(self, runs: list[RunSummary], sweep: Path, out: Path, problems: list[str]) -> None:
        self.runs, self.sweep, self.out = runs, sweep, out
        self.checkpoints = Checkpoints()
        self.problems = problems
        self.cases = sorted({r.case for r in runs if r.case is not None})

    @staticmethod
    def _image(path: Path, caption: str) -> str:
        return f"![{caption}]({path.name})\n\n*{caption}*"

    def _where(self, run: RunSummary) -> str:
        """The run's directory relative to the sweep (``.`` for a sweep that is a single run)."""
        try:
            return str(run.path.relative_to(self.sweep))
        except ValueError:
            return str(run.path)

    def section_runs(self) -> str:
        rows = [[f"`{self._where(r)}`", r.game, r.method, str(r.seed), str(r.learners), str(r.episodes),
                 f"{r.learning_time_s:.1f}", str(len(r.diverged))] for r in self.runs]
        text = _markdown_table(["run", "game", "method", "seed", "learners", "episodes", "learning time (s)",
                                "diverged"], rows)
        pooled_groups = [f"case {c} / {method_label(m)} ({len(select(self.runs, c, m))} runs)" for c in self.cases
                         for m in methods_in(select(self.runs, c)) if len(select(self.runs, c, m)) > 1]
        if pooled_groups:
            text += ("\n\n**Pooled** (their learners are counted together; make sure they differ only in seed): "
                     + "; ".join(pooled_groups) + ".")
        missing = missing_pieces(self.runs)
        if missing:
            text += "\n\n**Not in this sweep:** " + "; ".join(missing) + "."
        unknown = [str(r.path) for r in self.runs if r.case is None]
        if unknown:
            text += "\n\n**Runs of an unknown case** (left out of the tables): " + ", ".join(unknown) + "."
        return "## Runs\n\n" + text

    def section_capture_times(self) -> str:
        parts = ["## Capture times (Tables II and IV)",
                 "Capture time (s) from the paper's evaluation starts, learned pursuer against the classical evader: "
                 "median [min–max] over learners, for the **final** controller (end of training) and the **best** "
                 "one (kept by periodic greedy evaluation on training starts); `k/n ✗`: games without capture."]
        for case in (1, 2):
            if not select(self.runs, case):
                parts.append(f"### Case {case} ({paper.CAPTURE_TABLE[case]})\n\n_No case-{case} runs in this sweep._")
                continue
            note = ("\n\nCase 2 follows eqs. (42)–(46) as printed, which do not give the paper's classical row; "
                    "compare learned rows with our classical row." if case == 2 else "")
            parts.append(f"### Case {case} ({paper.CAPTURE_TABLE[case]})\n\n"
                         f"{table_capture_times(self.runs, case)}{note}")
        return "\n\n".join(parts)

    def section_within_classical(self) -> str:
        return ("## Learners within 5 % of classical\n\nA learner counts if it is within 5 % of the classical "
                "strategy at every evaluation start (definitions below).\n\n" + table_within_classical(self.runs))

    def section_learning_time(self) -> str:
        return ("## Learning time (Table VII, and Tables II and IV)\n\nOurs: the wall time of one process that "
                "trains all L learners of a run at once (mean over runs), without the periodic greedy evaluations "
                "that keep the best controller (their time is given apart); `÷ L` shares it out per learner, which "
                "is not what one learner alone would take. The paper's: one learner, 1000 episodes, MATLAB on a "
                "2.0 GHz Core 2 Duo.\n\n" + table_learning_time(self.runs))

    def _median_trainers(self, case: int, method: str, role: str) -> tuple[LearnerRef | None, Any, Any]:
        group = select(self.runs, case, method)
        ref = median_learner(group, role)
        if ref is None:
            return None, None, None
        return ref, self.checkpoints.trainer(ref.run, "best"), self.checkpoints.trainer(ref.run, "last")

    def _fuzzy_groups(self) -> list[tuple[int, str, str]]:
        out = []
        for case in self.cases:
            for method in methods_in(select(self.runs, case)):
                if method == "classical":
                    continue
                for role in _roles(select(self.runs, case, method)):
                    out.append((case, method, role))
        return out

    def section_decision_tables(self) -> str:
        parts = ["## Decision tables (Tables I, III, V, VI)",
                 "Consequents of the median learner's fuzzy controller (best and final), beside the paper's "
                 "QLFIS tables. Fuzzy actors only (tabular Q-learning has none)."]
        found = False
        for case, method, role in self._fuzzy_groups():
            ref, best, final = self._median_trainers(case, method, role)
            actor = fuzzy_actor(best, role) if best is not None else None
            if actor is None:
                continue
            found = True
            paper_name, reference = paper.DECISION_TABLES.get((case, role), (None, None))
            if method != "qlfis":
                paper_name, reference = None, None
            heading = f"### Case {case}, {method_label(method)}, {role}" + (f" ({paper_name})" if paper_name else "")
            final_actor = fuzzy_actor(final, role) if final is not None else None
            parts.append(f"{heading}\n\nMedian learner: learner {ref.index} of run `{self._where(ref.run)}`.\n\n"
                         f"{table_decision(actor, final_actor, ref.index, reference)}")
        if not found:
            parts.append("_No fuzzy controllers with checkpoints in this sweep._")
        return "\n\n".join(parts)

    def section_memberships(self) -> str:
        parts = ["## Membership functions before and after learning (Figs. 6, 7, 9, 10)"]
        found = False
        for case, method, role in self._fuzzy_groups():
            ref, best, final = self._median_trainers(case, method, role)
            actor = fuzzy_actor(best, role) if best is not None else None
            if actor is None:
                continue
            found = True
            figure = paper.MF_FIGURES.get((case, role)) if method == "qlfis" else None
            caption = (f"Case {case}, {method_label(method)}, {role}: input sets of the median learner "
                       f"(learner {ref.index}), initial (dashed), best controller (solid), final controller (dotted, "
                       "where it differs from the best)" + (f"; the paper's {figure}" if figure else ""))
            title = f"Case {case}, {method_label(method)}, {role}, learner {ref.index}"
            path = figure_memberships(actor, initial_actor(best, role), ref.index, title,
                                      self.out / f"mfs_case{case}_{method}_{role}.png",
                                      final=fuzzy_actor(final, role) if final is not None else None)
            parts.append(self._image(path, caption))
        if not found:
            parts.append("_No fuzzy controllers with checkpoints in this sweep._")
        return "\n\n".join(parts)

    def section_paths(self) -> str:
        parts = ["## Paths, learned (solid) against classical (dotted) (Figs. 8, 11–13)",
                 "From each evaluation start, the median learner's best controllers (learned roles) with the classical "
                 "strategy for the other role, against the classical pair; ○ pursuer start, + evader start."]
        found = False
        for case in self.cases:
            for method in methods_in(select(self.runs, case)):
                group = select(self.runs, case, method)
                roles = _roles(group)
                if not roles:
                    continue
                ref = median_learner(group, roles[0])
                trainer = self.checkpoints.trainer(ref.run, "best") if ref is not None else None
                if trainer is None:
                    continue
                found = True
                pairing = tuple("learned" if role in roles else "classical" for role in ("pursuer", "evader"))
                starts = ref.run.starts
                times, paths = play(trainer, pairing, starts)
                c_times, c_paths = play(trainer, CLASSICAL, starts)
                game = trainer.game
                steps = game_steps(times, game.max_steps, game.time_step)[ref.index]
                c_steps = game_steps(c_times, game.max_steps, game.time_step)
                learned = type(paths)(paths.pursuer[ref.index], paths.evader[ref.index])
                figure = paper.PATH_FIGURES.get((case, method))
                caption = (f"Case {case}, {method_label(method)}: {PAIRING_LABELS[pairing]} (solid, learner "
                           f"{ref.index}) and the classical pair (dotted)")
                caption += f"; the paper's {figure}" if figure else ""
                title = f"Case {case}, {method_label(method)}, learner {ref.index}: learned (solid), classical (dotted)"
                path = figure_paths(learned, c_paths, steps, c_steps, starts, title,
                                    self.out / f"paths_case{case}_{method}.png")
                parts.append(self._image(path, caption))
        if not found:
            parts.append("_No learned controllers with checkpoints in this sweep._")
        return "\n\n".join(parts)

    def section_case3(self) -> str:
        if not select(self.runs, 3):
            return "## Case 3: both players learn\n\n_No case-3 runs in this sweep._"
        parts = ["## Case 3: both players learn",
                 "Capture times (s) of every pairing, median [min–max] over learners. As the paper says, shorter is "
                 "not better here: a learned evader that is caught sooner has learned less.",
                 table_case3_capture_times(self.runs),
                 "Mean distance (m) between each learned car's path and the classical car's path from the same "
                 "start (definition below), median [min–max] over learners:"]
        entries = []
        for method in methods_in(select(self.runs, 3)):
            group = select(self.runs, 3, method)
            if method == "classical":
                continue
            for pairing in (("learned", "classical"), ("classical", "learned"), ("learned", "learned")):
                if not pooled(group, pairing, "final"):
                    continue
                for controller, kind in (("final", "last"), ("best", "best")):
                    per_car: dict[str, dict[Start, list[float]]] = {}
                    for run in group:
                        trainer = self.checkpoints.trainer(run, kind)
                        if trainer is None:
                            continue
                        alive = [k for k in range(run.learners) if k not in run.diverged_learners]
                        for car, d in path_distances(trainer, pairing, run.starts).items():
                            for s, start in enumerate(run.starts):
                                per_car.setdefault(car, {}).setdefault(start, []).extend(d[alive, s].tolist())
                    for car, values in per_car.items():
                        entries.append((method_label(method), PAIRING_LABELS[pairing], car, controller, values))
        parts.append(table_path_distances(entries) if entries else "_No case-3 checkpoints to replay._")
        return "\n\n".join(parts)

    def section_learning_curves(self) -> str:
        parts = ["## Learning curves",
                 "Per episode: the median over learners (line), inter-quartile band (dark) and min–max band (light) "
                 "of each learner's capture time (captured episodes) and capture rate, both as trailing means over "
                 "a few episodes; from the per-learner records in `last.pt` (TensorBoard's logged medians where a "
                 "checkpoint is missing). In case 3 the capture time is the learned pursuer's against the learned "
                 "evader."]
        found = False
        for case in self.cases:
            curves = {}
            for method in methods_in(select(self.runs, case)):
                if method == "classical":
                    continue
                found_runs = [c for c in (learning_curves(r) for r in select(self.runs, case, method)) if c is not None]
                if found_runs:
                    curves[method] = pool_curves(found_runs)
            if not curves:
                continue
            found = True
            caption = f"Case {case}: learning curves"
            if any(c.source == "tensorboard" for c in curves.values()):
                caption += " (some from TensorBoard medians only)"
            path = figure_learning_curves(curves, caption, self.out / f"learning_curves_case{case}.png")
            parts.append(self._image(path, caption))
        if not found:
            parts.append("_No training records in this sweep._")
        return "\n\n".join(parts)

    def section_problems(self) -> str:
        problems = self.problems + self.checkpoints.problems
        if not problems:
            return ""
        return "## What could not be read\n\n" + "\n".join(f"- {p}" for p in dict.fromkeys(problems))


def _definitions() -> str:
    doc = __doc__ or ""
    start = doc.index("Definitions")
    body = doc[start:].split("\n", 1)[1].strip()
    return "## Definitions\n\n" + re.sub(r"``([^`]+)``", r"`\1`", body)


def write_report(sweep_dir: str | Path, out_dir: str | Path | None = None) -> Path:
    """Write ``report.md`` and its figures for every run under ``sweep_dir``; returns the path of ``report.md``.

    ``out_dir`` defaults to ``<sweep_dir>/report``.
    """
    sweep = Path(sweep_dir)
    out = Path(out_dir) if out_dir is not None else sweep / "report"
    out.mkdir(parents=True, exist_ok=True)
    problems: list[str] = []
    runs = [r for r in collect(sweep, problems) if out.resolve() not in r.path.resolve().parents]
    report = _Report(runs, sweep, out, problems)
    header = (f"# Reproduction of Desouky & Schwartz (2011): report\n\nSweep: `{sweep}` — {len(runs)} run(s), "
              f"games {', '.join(f'case {c}' for c in report.cases) or 'none'}, methods "
              f"{', '.join(method_label(m) for m in methods_in(runs)) or 'none'}.")
    if not runs:
        sections = [header, "_No `results.json` under this directory._"]
    else:
        sections = [header, report.section_runs(), report.section_capture_times(), report.section_within_classical(),
                    report.section_learning_time(), report.section_decision_tables(), report.section_memberships(),
                    report.section_paths(), report.section_case3(), report.section_learning_curves(),
                    report.section_problems(), _definitions()]
    path = out / "report.md"
    path.write_text("\n\n".join(s for s in sections if s) + "\n")
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m fuzzytorch.report <sweep dir> [--out DIR]``."""
    parser = argparse.ArgumentParser(prog="python -m fuzzytorch.report", description=__doc__.split("\n", 1)[0])
    parser.add_argument("sweep_dir", type=Path, help="a sweep (or run) directory holding results.json files")
    parser.add_argument("--out", type=Path, default=None, help="output directory (default: <sweep_dir>/report)")
    args = parser.parse_args(argv)
    if not args.sweep_dir.is_dir():
        parser.error(f"not a directory: {args.sweep_dir}")
    print(write_report(args.sweep_dir, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
