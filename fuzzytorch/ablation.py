"""The ablation table of a sweep over QLFIS's open readings and remedies (``docs/ablation.md``).

``python -m fuzzytorch.ablation <sweep dir> [--out DIR]`` reads every run under the sweep (``results.json`` and
``last.pt``, via :func:`fuzzytorch.report.collect`), groups them by **cell** and case, and writes
``ablation_table.md``, ``ablation.json`` and ``ablation.png`` (by default into ``<sweep dir>/ablation``).

A run's cell is its ``+ablation=<cell>`` override (``conf/ablation/<cell>.yaml``, from Hydra's
``.hydra/overrides.yaml`` in the run directory); a run without one is the cell of its method (``qlfis_robust``,
``dai``, …).  Runs of the same cell and case are pooled.  Per cell, over its learners:

- **final / best within 5 %**: capture time ≤ 1.05 × classical at every evaluation start (the report's definition);
- **final captures from every start**, and **final collapsed**: captures from no evaluation start;
- **median excess**: per learner, the mean over the starts of (capture time ÷ classical − 1), a game without
  capture counting as slower than any capture; the median over learners ("—" when half of them miss a start);
- **sign pattern**: the final decision table has the signs of the paper's (Table I in case 1, Table III in
  case 2) at every entry whose magnitude there is at least 0.1 (six entries of Table I: its K(N,P) = −0.07,
  K(Z,Z) = 0.06 and K(P,N) = 0.02 are too close to 0 for their sign to describe the controller);
- **learning time**: the median over the cell's runs of the run's wall time for all its learners at once.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from fuzzytorch.paper import DECISION_TABLES as PAPER_DECISION_TABLES
from fuzzytorch.report import RunSummary, collect, load_payload

SIGN_THRESHOLD = 0.1


@dataclass
class CellSummary:
    """The ablation measures of one cell and case (shares in [0, 1])."""

    cell: str
    case: int
    learners: int
    final_within: float
    best_within: float
    final_all_capture: float
    final_collapsed: float
    median_excess: float | None  # final controllers; None when half the learners miss some start
    sign_pattern: float | None  # None for a method without a fuzzy actor
    learning_time_s: float


def run_cell(run: RunSummary) -> str:
    """The run's ablation cell: its ``+ablation=`` override, else its method."""
    overrides = run.path / ".hydra" / "overrides.yaml"
    if overrides.exists():
        for line in overrides.read_text().splitlines():
            item = line.strip().lstrip("-").strip().strip("'\"")
            if item.startswith(("+ablation=", "ablation=")):
                return item.split("=", 1)[1]
    return run.method


def learner_ratios(run: RunSummary, controller: str) -> np.ndarray:
    """``(L, S)`` capture time ÷ classical per learner and evaluation start; ``inf`` for a game without capture."""
    classical = run.classical
    times = run.times(("learned", "classical"), controller)
    starts = [s for s in times if classical.get(s)]
    out = np.full((run.learners, len(starts)), math.inf)
    for j, s in enumerate(starts):
        for k, t in enumerate(times[s]):
            if t is not None:
                out[k, j] = t / classical[s]
    return out


def sign_pattern_matches(consequents: np.ndarray, paper: Sequence[Sequence[float]],
                         threshold: float = SIGN_THRESHOLD) -> np.ndarray:
    """Bool ``(L,)``: each learner's 3×3 decision table (``(L, 9)``, rows δ, columns δ̇) has the paper's sign at
    every entry whose magnitude in the paper is at least ``threshold``."""
    reference = np.asarray(paper, dtype=float).reshape(-1)
    clear = np.abs(reference) >= threshold
    return (np.sign(consequents[:, clear]) == np.sign(reference[clear])).all(axis=1)


def final_consequents(run: RunSummary) -> np.ndarray | None:
    """The final actors' consequents ``(L, 9)`` from the run's ``last.pt``; None without a fuzzy actor."""
    path = run.checkpoint("last")
    payload = load_payload(path) if path is not None else None
    if payload is None:
        return None
    agent = payload["trainer"]["agents"].get("pursuer", {})
    values = agent.get("actor.consequents")
    if values is None or values.shape[1] != 9:
        return None
    return values.reshape(values.shape[0], 9).double().numpy()


def summarise(cell: str, case: int, runs: Sequence[RunSummary], tolerance: float = 0.05) -> CellSummary:
    """The measures of the module docstring over the pooled learners of ``runs`` (one cell, one case)."""
    final = np.concatenate([learner_ratios(r, "final") for r in runs])
    best = np.concatenate([learner_ratios(r, "best") for r in runs])
    limit = 1 + tolerance + 1e-9
    excess = np.mean(final - 1, axis=1)  # inf where a start was missed
    median = float(np.median(excess))
    signs = []
    paper = PAPER_DECISION_TABLES.get((case, "pursuer"))
    for run in runs:
        consequents = final_consequents(run)
        if consequents is None or paper is None:
            signs = None
            break
        signs.append(sign_pattern_matches(consequents, paper[1]))
    return CellSummary(
        cell=cell, case=case, learners=final.shape[0],
        final_within=float((final <= limit).all(1).mean()), best_within=float((best <= limit).all(1).mean()),
        final_all_capture=float(np.isfinite(final).all(1).mean()),
        final_collapsed=float((~np.isfinite(final)).all(1).mean()),
        median_excess=median if math.isfinite(median) else None,
        sign_pattern=float(np.concatenate(signs).mean()) if signs else None,
        learning_time_s=float(np.median([r.learning_time_s for r in runs])))


def summarise_sweep(sweep_dir: str | Path) -> list[CellSummary]:
    """Every (cell, case) of a sweep, in the order the cells first appear (cases 1, 2, … within a cell)."""
    groups: dict[tuple[str, int], list[RunSummary]] = {}
    for run in sorted(collect(sweep_dir), key=_job_order):
        if run.case is not None and run.method != "classical":
            groups.setdefault((run_cell(run), run.case), []).append(run)
    return [summarise(cell, case, runs) for (cell, case), runs in sorted(groups.items(), key=lambda kv: kv[0][1])]


def _job_order(run: RunSummary) -> tuple:
    """Hydra's job numbers in numeric order (``2`` before ``10``), other directories after, by path."""
    parts = run.path.name
    return (0, int(parts), "") if parts.isdigit() else (1, 0, str(run.path))


def _share(value: float | None) -> str:
    return "—" if value is None else f"{100 * value:.0f} %"


def markdown_table(cells: Sequence[CellSummary], labels: dict[str, str] | None = None) -> str:
    """One table per case: a row per cell."""
    labels = labels or {}
    out = []
    for case in sorted({c.case for c in cells}):
        out += [f"**Case {case}**", "",
                "| cell | learners | final within 5 % | best within 5 % | final captures from every start | final "
                "collapsed | median excess (final) | sign pattern (final) | learning time (s) |",
                "|---|---|---|---|---|---|---|---|---|"]
        for c in (c for c in cells if c.case == case):
            excess = "—" if c.median_excess is None else f"{100 * c.median_excess:+.1f} %"
            out.append(f"| {labels.get(c.cell, c.cell)} | {c.learners} | {_share(c.final_within)} | "
                       f"{_share(c.best_within)} | {_share(c.final_all_capture)} | {_share(c.final_collapsed)} | "
                       f"{excess} | {_share(c.sign_pattern)} | {c.learning_time_s:.0f} |")
        out.append("")
    return "\n".join(out)


def figure(cells: Sequence[CellSummary], path: Path) -> Path:
    """Grouped bars per cell: final within 5 % (solid) and final collapsed (hatched), one colour per case."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(c.cell for c in cells))
    cases = sorted({c.case for c in cells})
    width = 0.8 / max(1, len(cases))
    fig, ax = plt.subplots(figsize=(max(8, 0.75 * len(names)), 4.5))
    x = np.arange(len(names))
    for i, case in enumerate(cases):
        by_cell = {c.cell: c for c in cells if c.case == case}
        within = [100 * by_cell[n].final_within if n in by_cell else np.nan for n in names]
        collapsed = [100 * by_cell[n].final_collapsed if n in by_cell else np.nan for n in names]
        offset = (i - (len(cases) - 1) / 2) * width
        ax.bar(x + offset, within, width, color=f"C{i}", label=f"case {case}: final within 5 % of classical")
        ax.bar(x + offset, collapsed, width * 0.5, color="none", edgecolor="k", hatch="///",
               label="final collapsed (captures from no start)" if i == 0 else None)
    ax.set_xticks(x, names, rotation=35, ha="right")
    ax.set_ylabel("% of learners")
    ax.set_ylim(0, 100)
    ax.axhline(90, color="grey", ls=":", lw=1)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write(sweep_dir: str | Path, out_dir: str | Path | None = None) -> Path:
    """Write ``ablation_table.md``, ``ablation.json`` and ``ablation.png``; returns the table's path."""
    out = Path(out_dir) if out_dir is not None else Path(sweep_dir) / "ablation"
    out.mkdir(parents=True, exist_ok=True)
    cells = summarise_sweep(sweep_dir)
    (out / "ablation.json").write_text(json.dumps([asdict(c) for c in cells], indent=1))
    figure(cells, out / "ablation.png")
    table = out / "ablation_table.md"
    table.write_text(markdown_table(cells))
    return table


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sweep_dir")
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)
    path = write(args.sweep_dir, args.out)
    print(path.read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
