"""The report of a run on a game scored by its return (``game=pendulum``, ``mountain_car_continuous``,
``gymnasium``): Gymnasium's returns over the seeds, the learning curves, the learned rules of the median learner and
a plot of its policy over a 2-D slice of the state space.

``python -m fuzzytorch.report.returns RUN_DIR OUT_DIR`` writes ``OUT_DIR/returns.md`` and two figures.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import torch


def median_learner(returns: list[float | None]) -> int:
    """The index of the learner whose final return is the median one (the lower middle for an even count)."""
    finite = [(r, k) for k, r in enumerate(returns) if r is not None]
    if not finite:
        raise ValueError("every learner diverged: there is no median learner")
    return sorted(finite)[(len(finite) - 1) // 2][1]


def returns_report(run_dir: str | Path, out_dir: str | Path, threshold: float | None = None) -> Path:
    """Write the report of the run in ``run_dir`` into ``out_dir``; returns the markdown file.

    Args:
        run_dir: a run directory with ``results.json`` (holding ``final_returns``) and ``last.pt``.
        out_dir: where ``returns.md``, ``learning_curve.png`` and ``policy.png`` go.
        threshold: a return to count the learners reaching (e.g. Gymnasium's 90 for MountainCarContinuous).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from fuzzytorch.training import load_trainer

    run_dir, out = Path(run_dir), Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = json.loads((run_dir / "results.json").read_text())
    if "final_returns" not in results:
        raise ValueError(f"{run_dir}/results.json has no final_returns: not a run on a game scored by its return")
    trainer = load_trainer(run_dir / "last.pt")
    role = trainer.learning[0]
    agent = trainer.agents[role]
    lines = [f"# {results['game']} / {results['method']}: {results['learners']} learners (seeds {results['seed']}–"
             f"{results['seed'] + results['learners'] - 1}), {results['episodes']} episodes", ""]
    lines += ["| controller | median | quartiles | min | max | reaching the threshold |", "|---|---|---|---|---|---|"]
    for controller in ("final", "best"):
        values = np.array([v for v in results.get(f"{controller}_returns") or [] if v is not None], dtype=float)
        if values.size:
            q1, med, q3 = np.percentile(values, [25, 50, 75])
            reach = f"{int((values >= threshold).sum())} of {values.size}" if threshold is not None else "—"
            lines.append(f"| {controller} | {med:.1f} | {q1:.1f} – {q3:.1f} | {values.min():.1f} | "
                         f"{values.max():.1f} | {reach} |")
    lines += ["", f"Mean return over {results['return_episodes']} episodes of Gymnasium's own env (seeds 10000 + i); "
              f"learning time {results['learning_time_s']:.0f} s, {results['steps']} steps.", ""]

    figure, axis = plt.subplots(figsize=(6, 3.5))
    episodes = np.arange(1, trainer.E + 1)
    curves = trainer.returns
    axis.fill_between(episodes, *np.nanpercentile(curves, [25, 75], axis=0), alpha=0.3, label="quartiles")
    axis.plot(episodes, np.nanmedian(curves, axis=0), label="median over learners")
    axis.set(xlabel="episode", ylabel="episodic return (training)", title=results["game"])
    axis.legend()
    figure.tight_layout()
    figure.savefig(out / "learning_curve.png", dpi=120)
    plt.close(figure)
    lines += ["![learning curves](learning_curve.png)", ""]

    k = median_learner(results["final_returns"])
    actor = getattr(agent, "actor", None)
    if actor is not None and hasattr(actor, "decision_table"):
        lines += [f"The learned rules of the median learner ({k}, final return {results['final_returns'][k]:.1f}):",
                  "", actor.decision_table(k).to_markdown(), ""]
    lines += _policy_plot(trainer, role, k, out / "policy.png")  # any agent: a discrete one's action index
    path = out / "returns.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _policy_plot(trainer, role: str, k: int, path: Path) -> list[str]:
    """The median learner's greedy action over the first two observations (the others at the middle of their
    ranges)."""
    import matplotlib.pyplot as plt

    space = trainer.game.observation_space(role)
    ranges = space.ranges()
    grid = [torch.linspace(lo, hi, 61, dtype=trainer.dtype) for lo, hi in ranges[:2]]
    xs, ys = torch.meshgrid(*grid, indexing="ij")
    obs = torch.zeros(trainer.L, xs.numel(), len(space.names), dtype=trainer.dtype)
    for i, (lo, hi) in enumerate(ranges):
        obs[..., i] = (lo + hi) / 2
    obs[..., 0], obs[..., 1] = xs.reshape(-1), ys.reshape(-1)
    with torch.no_grad():
        action = trainer.agents[role].policy()(obs)[k].reshape(xs.shape)
    figure, axis = plt.subplots(figsize=(5, 4))
    mesh = axis.pcolormesh(xs.numpy(), ys.numpy(), action.numpy(), shading="auto", cmap="coolwarm")
    figure.colorbar(mesh, label="greedy action")
    axis.set(xlabel=space.names[0], ylabel=space.names[1], title=f"learner {k}")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    rest = ", ".join(space.names[2:])
    return ["![policy](policy.png)", "", f"(The greedy action over ({space.names[0]}, {space.names[1]})"
            + (f", {rest} at the middle of their ranges)." if rest else ").")]


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4):
        sys.exit("usage: python -m fuzzytorch.report.returns RUN_DIR OUT_DIR [THRESHOLD]")
    print(returns_report(sys.argv[1], sys.argv[2], float(sys.argv[3]) if len(sys.argv) == 4 else None))
