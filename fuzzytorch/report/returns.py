"""The report of a run on a game scored by its return (``game=pendulum``, ``mountain_car_continuous``,
``gymnasium``): Gymnasium's returns over the seeds, the learning curves, the learned rules of the median learner and
a plot of its policy over a 2-D slice of the state space.

``python -m fuzzytorch.report.returns RUN_DIR OUT_DIR`` writes ``OUT_DIR/returns.md`` and two figures (and, for
fuzzy Q-learning, ``rules.csv``: every rule's q-values).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import torch

from fuzzytorch.games.protocol import Discrete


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
    elif getattr(agent, "n_actions", None) is not None and hasattr(agent, "fis"):  # fuzzy Q-learning
        lines += [f"The learned rules of the median learner ({k}, final return {results['final_returns'][k]:.1f}):",
                  "", *q_rule_table(agent, k, plotted_inputs(trainer.game, role), out / "rules.csv"), ""]
    lines += _policy_plot(trainer, role, k, out / "policy.png")  # any agent: a discrete one's action index
    path = out / "returns.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def plotted_inputs(game, role: str) -> tuple[int, int]:
    """The indices of the two observations the policy is plotted over: the game's ``plot_inputs`` names (CartPole:
    θ and θ̇), else the first two."""
    names = list(game.observation_space(role).names)
    chosen = getattr(game, "plot_inputs", None) or names[:2]
    return names.index(chosen[0]), names.index(chosen[1])


def policy_grid(space, pair: tuple[int, int], points: int = 61) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Observations ``(points², n_obs)`` over the ranges of inputs ``pair`` (a ``points × points`` grid, the first
    input varying slowest), every other input at the middle of its range; and the grid's two coordinates."""
    ranges = space.ranges()
    xs, ys = torch.meshgrid(*(torch.linspace(*ranges[i], points, dtype=torch.float64) for i in pair), indexing="ij")
    obs = torch.tensor([(lo + hi) / 2 for lo, hi in ranges], dtype=torch.float64).repeat(xs.numel(), 1)
    obs[:, pair[0]], obs[:, pair[1]] = xs.reshape(-1), ys.reshape(-1)
    return obs, xs, ys


def q_rule_table(agent, k: int, pair: tuple[int, int], csv_path: Path) -> list[str]:
    """Fuzzy Q-learning's rules of learner ``k``: a markdown table over the sets of inputs ``pair`` (rows the first,
    columns the second; every other input at its middle set) whose cells hold the rule's greedy action and its
    q-values; every rule, its sets and q-values, goes to ``csv_path``."""
    from fuzzytorch.nn.membership import default_mf_labels

    fis = agent.fis
    counts, names = fis.rules.counts, list(fis.input_names)
    labels = [default_mf_labels(m) for m in counts]
    actions = list(fis.output_names)
    q = fis.consequents.detach()[k].reshape(*counts, len(actions))  # the grid: the first input varying slowest
    header = ["rule", *names, *(f"q_{a}" for a in actions), "greedy"]
    rows = [",".join(header)]
    for rule, index in enumerate(np.ndindex(*counts)):
        values = q[index]
        rows.append(",".join([str(rule), *(labels[i][j] for i, j in enumerate(index)),
                              *(f"{v:.6g}" for v in values.tolist()), actions[int(values.argmax())]]))
    csv_path.write_text("\n".join(rows) + "\n")
    a, b = pair
    rest = [i for i in range(len(names)) if i not in pair]
    lines = [f"| {names[a]} \\ {names[b]} | " + " | ".join(labels[b]) + " |", "|---" * (counts[b] + 1) + "|"]
    for i in range(counts[a]):
        cells = []
        for j in range(counts[b]):
            index = [m // 2 for m in counts]
            index[a], index[b] = i, j
            values = q[tuple(index)]
            best = actions[int(values.argmax())] if bool((values < values.max()).any()) else "tie"
            cells.append(f"{best} ({' / '.join(f'{v:.2f}' for v in values.tolist())})")
        lines.append(f"| {labels[a][i]} | " + " | ".join(cells) + " |")
    middle = ", ".join(f"{names[i]} {labels[i][counts[i] // 2]}" for i in rest)
    return [*lines, "", f"(Each cell: the rule's greedy action (tie: equal q-values) and its q-values "
            f"({' / '.join(actions)}); "
            + (f"{middle}; " if middle else "") + f"all {fis.n_rules} rules in [rules.csv](rules.csv).)"]


def _policy_plot(trainer, role: str, k: int, path: Path) -> list[str]:
    """The median learner's greedy action over two observations (the game's ``plot_inputs``, else the first two),
    the others at the middle of their ranges."""
    import matplotlib.pyplot as plt

    space = trainer.game.observation_space(role)
    pair = plotted_inputs(trainer.game, role)
    obs, xs, ys = policy_grid(space, pair)
    with torch.no_grad():
        action = trainer.agents[role].policy()(obs.to(trainer.dtype).expand(trainer.L, -1, -1))[k]
    figure, axis = plt.subplots(figsize=(5, 4))
    mesh = axis.pcolormesh(xs.numpy(), ys.numpy(), action.reshape(xs.shape).double().numpy(), shading="auto",
                           cmap="coolwarm")
    bar = figure.colorbar(mesh, label="greedy action")
    actions = trainer.game.action_space(role)
    if isinstance(actions, Discrete) and actions.names:  # a discrete action: its names at its indices
        bar.set_ticks(range(actions.n), labels=list(actions.names))
    names = space.names
    axis.set(xlabel=names[pair[0]], ylabel=names[pair[1]], title=f"learner {k}")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    rest = ", ".join(f"{names[i]} = {obs[0, i].item():g}" for i in range(len(names)) if i not in pair)
    return ["![policy](policy.png)", "", f"(The greedy action over ({names[pair[0]]}, {names[pair[1]]})"
            + (f", {rest}: the middle of their ranges)." if rest else ").")]


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4):
        sys.exit("usage: python -m fuzzytorch.report.returns RUN_DIR OUT_DIR [THRESHOLD]")
    print(returns_report(sys.argv[1], sys.argv[2], float(sys.argv[3]) if len(sys.argv) == 4 else None))
