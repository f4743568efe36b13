"""The report's Markdown tables: capture times (Tables II, IV, case 3), within 5 % of classical, learning time
(Table VII), decision tables (Tables I, III, V, VI), path distances."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from fuzzytorch import paper
from fuzzytorch.nn import TSK
from fuzzytorch.report.runs import (
    CLASSICAL,
    CONTROLLERS,
    EXPECTED_CASES,
    PAIRING_LABELS,
    PAPER_METHODS,
    RunSummary,
    Start,
    classical_times,
    method_label,
    methods_in,
    pooled,
    roles_of,
    select,
    start_label,
)
from fuzzytorch.report.statistics import evaluation_seconds, share_within_classical
from fuzzytorch.training.stats import format_times


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def table_capture_times(runs: Sequence[RunSummary], case: int) -> str:
    """Table II (case 1) or IV (case 2): capture time per evaluation start and method, ours beside the paper's.

    Our rows are ``median [min–max]`` over learners, for the final and the best controllers; the last columns
    count the games without capture and give the learning time (ours: every learner of a run at once).
    """
    runs = select(runs, case)
    classical = classical_times(runs, case)
    ref = paper.CAPTURE_TIMES.get(case, {})
    starts = list(classical) or list(ref.get("classical", {}))
    header = ["method", "controller", *(start_label(s) for s in starts), "no capture", "learning time (s)"]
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
    return markdown_table(header, rows)


def _methods_with_paper(runs: Sequence[RunSummary]) -> list[str]:
    """The paper's compared methods, then any other learned method of the sweep."""
    return [*PAPER_METHODS[1:], *(m for m in methods_in(runs) if m not in PAPER_METHODS)]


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
    header = ["method", "game", "controller", *(start_label(s) for s in starts), "no capture"]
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
    return markdown_table(header, rows)


def table_within_classical(runs: Sequence[RunSummary], tolerance: float = 0.05) -> str:
    """Share of learners within ``tolerance`` of the classical strategy, per game, method and learned role."""
    rows = []
    for case in sorted({r.case for r in runs if r.case is not None}):
        for method in methods_in(select(runs, case)):
            group = select(runs, case, method)
            for role in roles_of(group):
                cells = []
                for controller in CONTROLLERS:
                    k, n = share_within_classical(group, role, controller, tolerance)
                    cells.append(f"{k}/{n} ({100 * k / n:.0f} %)" if n else "—")
                rows.append([f"case {case}", method_label(method), role, *cells])
    if not rows:
        return "_No learned controllers in this sweep._"
    return markdown_table(["game", "method", "learned role", "final", "best"], rows)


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
        for method in [m for m in PAPER_METHODS[1:] if m not in methods and m in times] + methods:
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
    return markdown_table(header, rows)


def table_decision(best: TSK, final: TSK | None, learner: int, paper: list[list[float]] | None = None,
                   first: str = "best") -> str:
    """A learner's decision table (best controller, final controller) beside the paper's, in Table I's layout.

    ``first`` names the first controller's columns (``"final"`` for a run that kept no best controller, passed as
    ``best`` with ``final=None``)."""
    tables = [(first, best.decision_table(learner))]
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
    return markdown_table(header, rows)


def table_path_distances(entries: Sequence[tuple[str, str, str, str, dict[Start, list[float]]]]) -> str:
    """Rows ``(method, game, car, controller, distances per start over learners)`` as a Markdown table."""
    starts = list(entries[0][4]) if entries else []
    header = ["method", "game", "car", "controller", *(start_label(s) for s in starts), "mean over starts"]
    rows = []
    for method, pairing, car, controller, values in entries:
        cells = [_format_distance(values.get(s, [])) for s in starts]
        per_learner = np.mean([values[s] for s in starts], axis=0) if starts else []
        rows.append([method, pairing, car, controller, *cells, _format_distance(list(per_learner))])
    return markdown_table(header, rows)


def _format_distance(values: Sequence[float]) -> str:
    if len(values) == 0:
        return "—"
    if len(values) == 1:
        return f"{values[0]:.2f}"
    return f"{np.median(values):.2f} [{min(values):.2f}–{max(values):.2f}]"


def table_learning_speed(speeds: dict[str, Any], final_share: dict[str, tuple[int, int]]) -> str:
    """Per method: learners, the share within 5 % of classical at the last evaluation round and at the end
    (the final controller on the evaluation starts), how many ever got there, and the median episodes,
    environment steps and training wall time to get there (over the learners that did)."""
    def median(values: np.ndarray, fmt: str) -> str:
        values = values[np.isfinite(values)]
        return format(float(np.median(values)), fmt) if values.size else "—"

    rows = []
    for method, speed in speeds.items():
        reached = np.isfinite(speed.first_episode)
        k, n = final_share.get(method, (0, 0))
        rows.append([method_label(method), str(speed.learners), f"{speed.share[-1]:.0%}",
                     f"{k}/{n}" if n else "—", f"{int(reached.sum())}/{speed.learners}",
                     median(speed.first_episode, ".0f"), median(speed.first_steps, ",.0f"),
                     median(speed.first_seconds, ".1f")])
    return markdown_table(["method", "learners", "within 5 % at the last selection round",
                           "final controllers within 5 % (evaluation starts)", "ever within 5 %",
                           "median episodes to get there", "median env steps to get there",
                           "median training wall time to get there (s)"], rows)
