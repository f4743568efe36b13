"""Figures of fuzzy systems and games (matplotlib, imported lazily)."""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor

from fuzzytorch.nn import TSK, default_mf_labels
from fuzzytorch.nn import functional as F


def membership_curves(tsk: TSK, learner: int | None = None, span: float = 1.5, points: int = 400
                      ) -> list[tuple[Tensor, Tensor]]:
    """Per input, ``(x, μ)``: ``points`` values ``x`` spanning the centres' range widened by ``span`` widths, and the
    memberships ``μ`` ``(points, n_mfs)`` of eq. (10) there, as the layer computes them (Gaussian sets).

    Args:
        tsk: the system; for a layer with learners, ``learner`` picks one (default 0).
        span: how many widths beyond the outermost centres the ``x`` range reaches.
        points: how many ``x`` values per input.
    """
    mf = tsk.antecedent
    centers, sigmas = mf.centers.detach().cpu(), mf.sigmas.detach().cpu()
    if tsk.learners is not None:
        learner = 0 if learner is None else learner
        centers, sigmas = centers[learner], sigmas[learner]
    widths = F.positive(sigmas)
    curves = []
    for i in range(tsk.in_features):
        low = float((centers[i] - span * widths[i]).min())
        high = float((centers[i] + span * widths[i]).max())
        x = torch.linspace(low, high, points, dtype=torch.float64)
        mu = F.gaussian_log_memberships(x.unsqueeze(-1), centers[i:i + 1], sigmas[i:i + 1]).exp()[:, 0]  # eq. (10)
        curves.append((x, mu))
    return curves


def plot_memberships(tsk: TSK, learner: int | None = None, axes: Any = None, label_prefix: str = "",
                     style: str = "-", span: float = 1.5) -> Any:
    """Plot every input's membership functions (the paper's Figs. 6, 7, 9, 10, :func:`membership_curves`); returns
    the figure.

    Args:
        tsk: the system; for a layer with learners, ``learner`` picks one (default 0).
        axes: one matplotlib axis per input (a new figure if None).
        label_prefix, style: legend prefix and line style, to overlay "before" and "after".
        span: the x range is the centres' range widened by ``span`` widths.
    """
    import matplotlib

    if axes is None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    if axes is None:
        fig, axes = plt.subplots(1, tsk.in_features, figsize=(4.5 * tsk.in_features, 3.2), squeeze=False)
        axes = axes[0]
    fig = axes[0].figure
    counts = tsk.antecedent.counts  # the sets of each input (an input with fewer repeats its last: not drawn)
    for i, (ax, (x, mu)) in enumerate(zip(axes, membership_curves(tsk, learner, span), strict=True)):
        labels = default_mf_labels(counts[i])
        for j in range(counts[i]):
            ax.plot(x, mu[:, j], style, label=f"{label_prefix}{labels[j]}")
        ax.set_xlabel(tsk.input_names[i])
        ax.set_ylabel("membership")
        ax.set_ylim(0, 1.05)
        ax.legend(fontsize="small")
    fig.tight_layout()
    return fig
