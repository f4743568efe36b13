"""Draw every membership shape of ``fuzzytorch.nn`` as the layer computes it: docs/membership_shapes.png.

    python scripts/plot_membership_shapes.py

Each shape: three sets spread over [-1, 1] by ``ranges`` (neighbours crossing at 1/2, the dotted line), and below
their log-memberships over [-4, 4]: finite everywhere, also where a triangle or trapezoid is exactly 0 (there the
log goes on as ``log(tiny) - d²``, float64's ``log(tiny)`` being -708).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import torch

from fuzzytorch.nn import SHAPES, MembershipFunctions

OUT = Path(__file__).resolve().parents[1] / "docs" / "membership_shapes.png"


def main() -> None:
    x = torch.linspace(-2.0, 2.0, 801, dtype=torch.float64)
    far = torch.linspace(-4.0, 4.0, 801, dtype=torch.float64)
    fig, axes = plt.subplots(4, 3, figsize=(12, 10), constrained_layout=True,
                             gridspec_kw={"height_ratios": [3, 1.6, 3, 1.6]})
    for k, shape in enumerate(SHAPES):
        top, bottom = axes[2 * (k // 3), k % 3], axes[2 * (k // 3) + 1, k % 3]
        sets = MembershipFunctions(1, 3, shape, ranges=[(-1.0, 1.0)], dtype=torch.float64)
        with torch.no_grad():
            mu = sets.memberships(x.unsqueeze(-1))[:, 0]
            log_mu = sets(far.unsqueeze(-1))[:, 0]
        for j in range(3):
            top.plot(x, mu[:, j], lw=2, label=f"set {j + 1}")
            bottom.plot(far, log_mu[:, j], lw=1)
        top.axhline(0.5, color="k", lw=0.6, ls=":")
        top.set_title(f'"{shape}"\n{", ".join(SHAPES[shape].parameters)}', fontsize=9)
        top.set_ylim(-0.05, 1.08)
        bottom.set_xlabel("x")
        bottom.tick_params(labelsize=7)
        if k % 3 == 0:
            top.set_ylabel("μ(x)")
            bottom.set_ylabel("log μ(x)", fontsize=8)
    axes[0, 0].legend(fontsize=7, loc="center left")
    fig.suptitle("fuzzytorch.nn membership shapes: three sets over ranges=[(-1, 1)], and their log-memberships "
                 "further out (finite everywhere)", fontsize=10)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=100)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
