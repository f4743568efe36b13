"""Gaussian membership functions, eq. (10) of Desouky & Schwartz (2011)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

from . import functional as F
from ._learners import check_input, check_learners, expand_to_learners, shared_input, view_for_input


def default_mf_labels(n_mfs: int) -> list[str]:
    """Linguistic labels for ``n_mfs`` evenly spaced sets: N/Z/P for three, as in the paper's Table I."""
    known = {
        1: ["A"],
        2: ["N", "P"],
        3: ["N", "Z", "P"],
        5: ["NB", "NS", "Z", "PS", "PB"],
        7: ["NB", "NM", "NS", "Z", "PS", "PM", "PB"],
    }
    return known.get(n_mfs, [f"A{j + 1}" for j in range(n_mfs)])


class GaussianMF(nn.Module):
    r"""``n_mfs`` Gaussian membership functions on each of ``in_features`` inputs.

    .. math:: \mu_{ij}(x_i) = \exp\left(-\left(\frac{x_i - m_{ij}}{\sigma_{ij}}\right)^2\right)   \quad \text{eq. (10)}

    The layer returns **log**-memberships, ``-((x - m) / s)^2``, so that rule bases can combine them in the log
    domain and never underflow.  The width used is ``s = |sigma| + eps`` (``eps`` from ``torch.finfo``): it stays
    positive whatever an optimizer does to ``sigma`` and, unlike a clamp, keeps the paper's gradient (28) for
    ``sigma > 0``.

    Args:
        in_features: number of inputs ``N``.
        n_mfs: membership functions per input ``M``.
        learners: number ``L`` of independent systems held by the layer (a leading dim on every parameter);
            ``None`` for a single system without that dim.
        ranges: ``[(low, high)] * N``: centres evenly spaced over each range, widths such that neighbours cross
            at membership 0.5.  Used when ``centers``/``sigmas`` are not given; default ``(-1, 1)`` for every input.
        centers: explicit centres, shape ``(N, M)`` or ``(L, N, M)``.
        sigmas: explicit widths (> 0), shape ``(N, M)`` or ``(L, N, M)``.
        center_jitter: each learner's initial centres move by a uniform amount in ``[-j, j]`` times the smallest
            gap between neighbouring centres of that input (the width for a single set), ``0 <= j < 0.5``, so that
            the ``L`` systems start apart and the sets keep their order; 0 (default): all start alike.
        generator: the ``torch.Generator`` of the jitter (drawn on the CPU in float64, so a seed gives the same
            centres for every dtype and device); default: torch's global one.

    Shape:
        - Input: ``(*, N)``, or ``(L, *, N)`` with learners; ``(1, *, N)`` or ``(N,)`` gives the same input to every
          learner.
        - Output: ``(*, N, M)`` log-memberships, or ``(L, *, N, M)``.

    Examples::

        >>> mf = GaussianMF(2, 3, ranges=[(-1.0, 1.0), (-2.0, 2.0)])
        >>> mf(torch.zeros(5, 2)).shape
        torch.Size([5, 2, 3])
        >>> ensemble = GaussianMF(2, 3, learners=4, center_jitter=0.2, generator=torch.Generator().manual_seed(0))
        >>> ensemble(torch.zeros(1, 5, 2)).shape  # one batch, shared by the 4 learners
        torch.Size([4, 5, 2, 3])
    """

    def __init__(
        self,
        in_features: int,
        n_mfs: int,
        *,
        learners: int | None = None,
        ranges: Sequence[tuple[float, float]] | None = None,
        centers: Tensor | Sequence | None = None,
        sigmas: Tensor | Sequence | None = None,
        center_jitter: float = 0.0,
        generator: torch.Generator | None = None,
        device: torch.device | str | None = None,
        dtype: torch.dtype | None = None,
    ) -> None:
        super().__init__()
        if not isinstance(in_features, int) or in_features < 1:
            raise ValueError(f"in_features must be an integer >= 1, got {in_features!r}")
        if not isinstance(n_mfs, int) or n_mfs < 1:
            raise ValueError(f"n_mfs must be an integer >= 1, got {n_mfs!r}")
        check_learners(learners)
        if not (isinstance(center_jitter, int | float) and 0.0 <= center_jitter < 0.5):
            raise ValueError(f"center_jitter must be in [0, 0.5) (a fraction of the gap between centres), got "
                             f"{center_jitter!r}")
        self.in_features = in_features
        self.n_mfs = n_mfs
        self.learners = learners
        factory = {"device": device, "dtype": dtype or torch.get_default_dtype()}

        init_centers, init_sigmas = self._initial_values(ranges, factory["dtype"])
        if centers is not None:
            init_centers = torch.as_tensor(centers, dtype=factory["dtype"])
        if sigmas is not None:
            init_sigmas = torch.as_tensor(sigmas, dtype=factory["dtype"])
            if not bool((init_sigmas > 0).all()):
                raise ValueError("sigmas must all be > 0")
        shape = (in_features, n_mfs)
        init_centers = expand_to_learners(init_centers, learners, shape, "centers")
        init_sigmas = expand_to_learners(init_sigmas, learners, shape, "sigmas")
        if center_jitter > 0:
            init_centers = _jittered(init_centers, init_sigmas, center_jitter, generator)
        init_centers, init_sigmas = init_centers.to(**factory), init_sigmas.to(**factory)
        # Kept (not saved in state_dict) so that reset_parameters() can restore the constructor's values.
        self.register_buffer("_initial_centers", init_centers, persistent=False)
        self.register_buffer("_initial_sigmas", init_sigmas, persistent=False)
        self.centers = nn.Parameter(torch.empty_like(init_centers))
        self.sigmas = nn.Parameter(torch.empty_like(init_sigmas))
        self.reset_parameters()

    def _initial_values(
        self, ranges: Sequence[tuple[float, float]] | None, dtype: torch.dtype
    ) -> tuple[Tensor, Tensor]:
        if ranges is None:
            ranges = [(-1.0, 1.0)] * self.in_features
        if len(ranges) != self.in_features:
            raise ValueError(f"ranges must give one (low, high) per input ({self.in_features}), got {len(ranges)}")
        centers, sigmas = [], []
        for i, (low, high) in enumerate(ranges):
            if not high > low:
                raise ValueError(f"ranges[{i}] must satisfy low < high, got ({low}, {high})")
            if self.n_mfs == 1:
                centers.append(torch.tensor([(low + high) / 2], dtype=dtype))
                sigmas.append(torch.tensor([(high - low) / 2], dtype=dtype))
                continue
            centers.append(torch.linspace(low, high, self.n_mfs, dtype=dtype))
            spacing = (high - low) / (self.n_mfs - 1)
            # Neighbouring sets cross at membership 0.5: exp(-(spacing / (2 s))^2) = 1/2.
            sigmas.append(torch.full((self.n_mfs,), spacing / (2 * math.sqrt(math.log(2))), dtype=dtype))
        return torch.stack(centers), torch.stack(sigmas)

    def reset_parameters(self) -> None:
        """Restore the centres and widths given at construction (or derived from ``ranges``)."""
        with torch.no_grad():
            self.centers.copy_(self._initial_centers)
            self.sigmas.copy_(self._initial_sigmas)

    @property
    def widths(self) -> Tensor:
        """The widths actually used, ``|sigma| + eps`` (always > 0)."""
        return self.sigmas.abs() + torch.finfo(self.sigmas.dtype).eps

    def forward(self, x: Tensor) -> Tensor:
        """Log-memberships ``-((x - m) / s)^2`` of every input in every set, shape ``(..., N, M)``."""
        check_input(x, self.learners, self.in_features, type(self).__name__)
        x = shared_input(x, self.learners)
        centers = view_for_input(self.centers, self.learners, x)
        sigmas = view_for_input(self.sigmas, self.learners, x)
        return F.gaussian_log_memberships(x, centers, sigmas)  # log of eq. (10)

    def memberships(self, x: Tensor) -> Tensor:
        """Membership values of eq. (10), ``exp`` of :meth:`forward`."""
        return self(x).exp()

    def extra_repr(self) -> str:
        learners = f", learners={self.learners}" if self.learners is not None else ""
        return f"in_features={self.in_features}, n_mfs={self.n_mfs}{learners}"


def _jittered(centers: Tensor, sigmas: Tensor, jitter: float, generator: torch.Generator | None) -> Tensor:
    """``centers`` ``(*, N, M)`` each moved by ``U(-jitter, jitter)`` times its input's smallest gap between
    neighbouring centres (its width when ``M == 1``): with ``jitter < 0.5`` no two sets swap."""
    centers = centers.detach().cpu().double()
    if centers.shape[-1] > 1:
        gap = centers.sort(-1).values.diff(dim=-1).min(-1, keepdim=True).values
    else:
        gap = sigmas.detach().cpu().double().abs()
    noise = torch.rand(centers.shape, generator=generator, dtype=torch.float64) * 2 - 1
    return centers + jitter * gap * noise
