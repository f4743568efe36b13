"""The report's figures: membership functions (Figs. 6, 7, 9, 10), paths (Figs. 8, 11–13), learning curves."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from fuzzytorch._io import write_with
from fuzzytorch.nn import TSK
from fuzzytorch.report.runs import Start, method_label, start_label
from fuzzytorch.report.statistics import Curves, curve_bands


def save_figure(fig: Any, path: Path) -> None:
    """Write ``fig`` as a PNG to ``path`` safely (a temporary file renamed over it; never through a link)."""
    write_with(path, lambda file: fig.savefig(file, format="png", dpi=100))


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
    save_figure(fig, path)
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
        ax.set_title(f"evader start {start_label(start)}", fontsize="small")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    for ax in axes.flat[len(starts):]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize="x-small")
    fig.suptitle(title, fontsize="medium")
    fig.tight_layout()
    save_figure(fig, path)
    return path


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
    save_figure(fig, path)
    return path


def figure_learning_speed(speeds: dict[str, Any], title: str, path: Path) -> Path:
    """The share of learners within 5 % of classical at every selection start against episodes and against
    training wall time, one line per method (:class:`~fuzzytorch.report.statistics.LearningSpeed`)."""
    fig, axes = _figure(1, 2, 5.2, 3.6)
    for i, (method, speed) in enumerate(speeds.items()):
        label = f"{method_label(method)} (L = {speed.learners})"
        axes[0, 0].plot(speed.episodes, speed.share, "o-", color=f"C{i}", markersize=3, label=label)
        axes[0, 1].plot(np.maximum(speed.seconds, 1e-2), speed.share, "o-", color=f"C{i}", markersize=3, label=label)
    axes[0, 0].set_xlabel("episode")
    axes[0, 1].set_xlabel("training wall time (s; a batch of learners shares one clock)")
    axes[0, 1].set_xscale("log")
    for ax in axes[0]:
        ax.set_ylabel("share within 5 % of classical")
        ax.set_ylim(-0.02, 1.02)
        ax.legend(fontsize="x-small")
    fig.suptitle(title, fontsize="medium")
    fig.tight_layout()
    save_figure(fig, path)
    return path
