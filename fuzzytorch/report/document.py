"""The report as a document: its sections in order, each written from the tables, statistics and figures."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from fuzzytorch import paper
from fuzzytorch._io import refuse_symlink, safe_name, write_text
from fuzzytorch.report.definitions import DEFINITIONS
from fuzzytorch.report.evader import is_evader_experiment, section_evader
from fuzzytorch.report.figures import (
    figure_learning_curves,
    figure_learning_speed,
    figure_memberships,
    figure_paths,
)
from fuzzytorch.report.runs import (
    CLASSICAL,
    PAIRING_LABELS,
    Checkpoints,
    RunSummary,
    Start,
    collect,
    fuzzy_actor,
    initial_actor,
    load_payload,
    method_label,
    methods_in,
    missing_pieces,
    pooled,
    roles_of,
    select,
)
from fuzzytorch.report.statistics import (
    LearnerRef,
    game_steps,
    learning_curves,
    learning_speed,
    median_learner,
    path_distances,
    play,
    pool_curves,
    share_within_classical,
)
from fuzzytorch.report.tables import (
    markdown_table,
    table_capture_times,
    table_case3_capture_times,
    table_decision,
    table_learning_speed,
    table_learning_time,
    table_path_distances,
    table_within_classical,
)


class _Report:
    """Builds the report's sections in order; each ``section_*`` returns Markdown and writes its figures."""

    def __init__(self, runs: list[RunSummary], sweep: Path, out: Path, problems: list[str],
                 left_out: list[RunSummary]) -> None:
        self.runs, self.sweep, self.out, self.left_out = runs, sweep, out, left_out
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
                 r.describe_status(), f"{r.learning_time_s:.1f}", str(len(r.diverged))]
                for r in sorted([*self.runs, *self.left_out], key=lambda r: r.path)]
        text = markdown_table(["run", "game", "method", "seed", "learners", "episodes", "status", "learning time (s)",
                               "diverged"], rows)
        if self.left_out:
            text += ("\n\n**Left out of every table and figure** (not finished, so not comparable with finished runs; "
                     "continue them with `python train.py resume=<run>/last.pt hydra.run.dir=<run>`): "
                     + "; ".join(f"`{self._where(r)}` ({r.describe_status()})" for r in self.left_out) + ".")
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
        best = self.checkpoints.trainer(ref.run, "best") if ref.run.has_best else None  # eval.every=0: none
        return ref, best, self.checkpoints.trainer(ref.run, "last")

    @staticmethod
    def _no_best(ref: LearnerRef) -> str:
        return "" if ref.run.has_best else " The run kept no best controller (`eval.every=0`): its final one is shown."

    def _fuzzy_groups(self) -> list[tuple[int, str, str]]:
        out = []
        for case in self.cases:
            for method in methods_in(select(self.runs, case)):
                if method == "classical":
                    continue
                for role in roles_of(select(self.runs, case, method)):
                    out.append((case, method, role))
        return out

    def section_decision_tables(self) -> str:
        parts = ["## Decision tables (Tables I, III, V, VI)",
                 "Consequents of the median learner's fuzzy controller (best and final), beside the paper's "
                 "QLFIS tables. Fuzzy actors only (tabular Q-learning has none)."]
        found = False
        for case, method, role in self._fuzzy_groups():
            ref, best, final = self._median_trainers(case, method, role)
            shown = best if ref is not None and ref.run.has_best else final
            actor = fuzzy_actor(shown, role) if shown is not None else None
            if actor is None:
                continue
            found = True
            paper_name, reference = paper.DECISION_TABLES.get((case, role), (None, None))
            if method != "qlfis":
                paper_name, reference = None, None
            heading = f"### Case {case}, {method_label(method)}, {role}" + (f" ({paper_name})" if paper_name else "")
            final_actor = fuzzy_actor(final, role) if final is not None and shown is not final else None
            table = table_decision(actor, final_actor, ref.index, reference, first="best" if shown is best else "final")
            parts.append(f"{heading}\n\nMedian learner: learner {ref.index} of run `{self._where(ref.run)}`."
                         f"{self._no_best(ref)}\n\n{table}")
        if not found:
            parts.append("_No fuzzy controllers with checkpoints in this sweep._")
        return "\n\n".join(parts)

    def section_memberships(self) -> str:
        parts = ["## Membership functions before and after learning (Figs. 6, 7, 9, 10)"]
        found = False
        for case, method, role in self._fuzzy_groups():
            ref, best, final = self._median_trainers(case, method, role)
            shown = best if ref is not None and ref.run.has_best else final
            actor = fuzzy_actor(shown, role) if shown is not None else None
            if actor is None:
                continue
            found = True
            figure = paper.MF_FIGURES.get((case, role)) if method == "qlfis" else None
            layers = ("best controller (solid), final controller (dotted, where it differs from the best)"
                      if shown is best else "final controller (solid; the run kept no best one)")
            caption = (f"Case {case}, {method_label(method)}, {role}: input sets of the median learner "
                       f"(learner {ref.index}), initial (dashed), {layers}" + (f"; the paper's {figure}" if figure
                                                                               else ""))
            title = f"Case {case}, {method_label(method)}, {role}, learner {ref.index}"
            path = figure_memberships(actor, initial_actor(shown, role), ref.index, title,
                                      self.out / f"mfs_case{case}_{safe_name(method)}_{role}.png",
                                      final=fuzzy_actor(final, role) if final is not None and shown is best else None)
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
                roles = roles_of(group)
                if not roles:
                    continue
                ref = median_learner(group, roles[0])
                kind = "best" if ref is not None and ref.run.has_best else "last"  # eval.every=0: the final one
                trainer = self.checkpoints.trainer(ref.run, kind) if ref is not None else None
                if trainer is None:
                    continue
                found = True
                pairing = tuple("learned" if role in roles else "classical" for role in ("pursuer", "evader"))
                starts = ref.run.starts
                times, paths = play(trainer, pairing, starts)
                c_times, c_paths = play(trainer, CLASSICAL, starts)
                game = trainer.game.rules
                steps = game_steps(times, game.max_steps, game.time_step)[ref.index]
                c_steps = game_steps(c_times, game.max_steps, game.time_step)
                learned = type(paths)(paths.pursuer[ref.index], paths.evader[ref.index])
                figure = paper.PATH_FIGURES.get((case, method))
                caption = (f"Case {case}, {method_label(method)}: {PAIRING_LABELS[pairing]} (solid, learner "
                           f"{ref.index}) and the classical pair (dotted)")
                caption += f"; the paper's {figure}" if figure else ""
                caption += "" if kind == "best" else "; final controllers (the run kept no best ones)"
                title = f"Case {case}, {method_label(method)}, learner {ref.index}: learned (solid), classical (dotted)"
                path = figure_paths(learned, c_paths, steps, c_steps, starts, title,
                                    self.out / f"paths_case{case}_{safe_name(method)}.png")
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
                        if kind == "best" and not run.has_best:
                            continue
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

    def section_learning_speed(self) -> str:
        parts = ["## Learning speed",
                 "At each periodic greedy evaluation (every `eval.every` episodes, on the 16 selection starts: "
                 "training starts, never the reported ones), the share of learners whose greedy controller is "
                 "within 5 % of the classical strategy at every selection start (a learned evader: the classical "
                 "pursuer needs at least 95 % of the classical time). Against episodes, and against the training "
                 "wall time (evaluations excluded; the learners of one process share its clock, so a batch of 32 is "
                 "read at the time it took all 32)."]
        found = False
        for case in self.cases:
            for role in ("pursuer", "evader"):
                speeds, final = {}, {}
                for method in methods_in(select(self.runs, case)):
                    group = select(self.runs, case, method)
                    if method == "classical" or role not in roles_of(group):
                        continue
                    speed = learning_speed(group, role)
                    if speed is not None:
                        speeds[method] = speed
                        final[method] = share_within_classical(group, role, "final")
                if not speeds:
                    continue
                found = True
                caption = f"Case {case}, learned {role}: share of learners within 5 % of classical"
                path = figure_learning_speed(speeds, caption, self.out / f"learning_speed_case{case}_{role}.png")
                parts.append(f"### Case {case}, learned {role}\n\n{self._image(path, caption)}\n\n"
                             f"{table_learning_speed(speeds, final)}")
        if not found:
            parts.append("_No per-start evaluation records in this sweep (runs written before fuzzytorch kept them, "
                         "or `eval.every=0`)._")
        return "\n\n".join(parts)

    def section_problems(self) -> str:
        problems = self.problems + self.checkpoints.problems
        if not problems:
            return ""
        return "## What could not be read\n\n" + "\n".join(f"- {p}" for p in dict.fromkeys(problems))


def _definitions() -> str:
    return "## Definitions\n\n" + re.sub(r"``([^`]+)``", r"`\1`", DEFINITIONS)


def write_report(sweep_dir: str | Path, out_dir: str | Path | None = None) -> Path:
    """Write ``report.md`` and its figures for every run under ``sweep_dir``; returns the path of ``report.md``.

    ``out_dir`` defaults to ``<sweep_dir>/report``.
    """
    sweep = Path(sweep_dir)
    out = Path(out_dir) if out_dir is not None else sweep / "report"
    out.mkdir(parents=True, exist_ok=True)
    path = out / "report.md"
    refuse_symlink(path)  # before any work: a planted link is refused, never written through
    problems: list[str] = []
    found = [r for r in collect(sweep, problems) if out.resolve() not in r.path.resolve().parents]
    for r in found:  # every unreadable checkpoint is named, not only those a figure needed
        for kind in ("last", "best"):
            if r.checkpoint(kind) is not None:
                load_payload(r.checkpoint(kind), problems)
    runs = [r for r in found if r.finished]  # a paused, interrupted or diverged run is listed, never pooled
    experiments = [r for r in runs if is_evader_experiment(r)]  # their own section, never pooled with case 3
    runs = [r for r in runs if not is_evader_experiment(r)]
    report = _Report(runs, sweep, out, problems, left_out=[r for r in found if not r.finished])
    unfinished = len(found) - len(runs) - len(experiments)
    header = (f"# Reproduction of Desouky & Schwartz (2011): report\n\nSweep: `{sweep}` — {len(runs)} finished "
              f"run(s){f' ({unfinished} left out, not finished)' if unfinished else ''}"
              f"{f' and {len(experiments)} of the evader experiment' if experiments else ''}, "
              f"games {', '.join(sorted({r.game for r in runs + experiments})) or 'none'}, methods "
              f"{', '.join(method_label(m) for m in methods_in(runs + experiments)) or 'none'}.")
    if not found:
        sections = [header, "_No `results.json` under this directory._"]
    elif not runs and not experiments:
        sections = [header, report.section_runs(), "_No finished run under this directory._"]
    elif not runs:
        sections = [header, section_evader(experiments, out, report.checkpoints), _definitions()]
    else:
        sections = [header, report.section_runs(), report.section_capture_times(), report.section_within_classical(),
                    report.section_learning_time(), report.section_decision_tables(), report.section_memberships(),
                    report.section_paths(), report.section_case3(), report.section_learning_curves(),
                    report.section_learning_speed(), section_evader(experiments, out, report.checkpoints),
                    report.section_problems(), _definitions()]
    write_text(path, "\n\n".join(s for s in sections if s) + "\n")
    return path
