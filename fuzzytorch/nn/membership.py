"""Membership functions: Gaussian (eq. (10) of Desouky & Schwartz (2011)) and the other usual shapes.

Every shape is one log-membership function in :mod:`fuzzytorch.nn.functional`; :data:`SHAPES` names, for each, its
parameters, its sets spread over a range, and how to read a set in words.  :class:`MembershipFunctions` holds the
parameters of ``S`` sets on each of ``N`` inputs (``L`` learners in front) for any shape; :class:`GaussianMF` is
the paper's Gaussian one.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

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


@dataclass(frozen=True)
class Shape:
    """One membership shape: what :class:`MembershipFunctions` needs to hold, spread and describe its sets.

    Attributes:
        name: the ``membership=`` name.
        parameters: parameter names, ``"centers"`` first; each is ``(*, N, S)``.
        log_memberships: the function of :mod:`fuzzytorch.nn.functional`, ``(x, *parameters) -> (*, N, S)``.
        lengths: the parameters that are lengths (used as ``|value| + eps``; given values must be ``> 0``, or
            ``>= 0`` for ``plateaus``).
        spread: ``(low, high, m, dtype) -> {name: (m,)}``: ``m`` sets evenly over ``[low, high]``, neighbours
            crossing at membership 1/2.
        scale: ``{name: tensor} -> (*, N, S)``: each set's extent beyond its centre (where it has fallen off).
        describe: ``({name: float}, precision) -> str``: one set in words, e.g. ``"about 0.31 (±0.52)"``.
    """

    name: str
    parameters: tuple[str, ...]
    log_memberships: Callable[..., Tensor]
    lengths: tuple[str, ...]
    spread: Callable[[float, float, int, torch.dtype], dict[str, Tensor]]
    scale: Callable[[Mapping[str, Tensor]], Tensor]
    describe: Callable[[Mapping[str, float], int], str]

    def __reduce__(self) -> tuple[Callable[[str], Shape], tuple[str]]:
        """Pickle a shape by its name (its functions are lambdas): layers pickle, estimators holding them too."""
        return _shape_named, (self.name,)


def _shape_named(name: str) -> Shape:
    return SHAPES[name]


def _even(low: float, high: float, m: int, dtype: torch.dtype) -> tuple[Tensor, float]:
    """``m`` centres evenly over ``[low, high]`` (one in the middle for ``m = 1``) and half the gap between
    neighbours (half the range for ``m = 1``)."""
    if m == 1:
        return torch.tensor([(low + high) / 2], dtype=dtype), (high - low) / 2
    return torch.linspace(low, high, m, dtype=dtype), (high - low) / (2 * (m - 1))


def _gaussian_spread(low: float, high: float, m: int, dtype: torch.dtype) -> dict[str, Tensor]:
    centers, _ = _even(low, high, m, dtype)
    if m == 1:
        return {"centers": centers, "sigmas": torch.tensor([(high - low) / 2], dtype=dtype)}
    spacing = (high - low) / (m - 1)
    # Neighbouring sets cross at membership 0.5: exp(-(spacing / (2 s))^2) = 1/2.
    return {"centers": centers, "sigmas": torch.full((m,), spacing / (2 * math.sqrt(math.log(2))), dtype=dtype)}


def _full(m: int, value: float, dtype: torch.dtype) -> Tensor:
    return torch.full((m,), value, dtype=dtype)


def _triangular_spread(low: float, high: float, m: int, dtype: torch.dtype) -> dict[str, Tensor]:
    centers, half = _even(low, high, m, dtype)  # feet at the neighbours' centres: 1/2 halfway
    return {"centers": centers, "left_widths": _full(m, 2 * half, dtype), "right_widths": _full(m, 2 * half, dtype)}


def _plateau_spread(gaussian: bool) -> Callable[[float, float, int, torch.dtype], dict[str, Tensor]]:
    def spread(low: float, high: float, m: int, dtype: torch.dtype) -> dict[str, Tensor]:
        centers, half = _even(low, high, m, dtype)  # the top covers half of each gap, 1/2 halfway
        width = half / 2 / math.sqrt(math.log(2)) if gaussian else half
        return {"centers": centers, "plateaus": _full(m, half / 2, dtype), "left_widths": _full(m, width, dtype),
                "right_widths": _full(m, width, dtype)}
    return spread


def _bell_spread(low: float, high: float, m: int, dtype: torch.dtype) -> dict[str, Tensor]:
    centers, half = _even(low, high, m, dtype)
    return {"centers": centers, "sigmas": _full(m, half, dtype), "slopes": _full(m, 2.0, dtype)}


def _sigmoid_spread(low: float, high: float, m: int, dtype: torch.dtype) -> dict[str, Tensor]:
    centers, half = _even(low, high, m, dtype)  # from 1/4 to 3/4 over one gap; the lower half of the sets falls
    slopes = torch.where(torch.arange(m) < m // 2, -1.0, 1.0).to(dtype) * (math.log(3) / half)
    return {"centers": centers, "slopes": slopes}


def _n(value: float, precision: int) -> str:
    text = f"{value:.{precision}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text


def _plateau_scale(p: Mapping[str, Tensor]) -> Tensor:
    return p["plateaus"].abs() + torch.maximum(p["left_widths"].abs(), p["right_widths"].abs())


def _between(v: Mapping[str, float], k: int) -> str:
    c, p = v["centers"], abs(v["plateaus"])
    return f"between {_n(c - p, k)} and {_n(c + p, k)}"


SHAPES: dict[str, Shape] = {shape.name: shape for shape in (
    Shape("gaussian", ("centers", "sigmas"), F.gaussian_log_memberships, ("sigmas",), _gaussian_spread,
          lambda p: p["sigmas"].abs(),
          lambda v, k: f"about {_n(v['centers'], k)} (±{_n(abs(v['sigmas']), k)})"),
    Shape("triangular", ("centers", "left_widths", "right_widths"), F.triangular_log_memberships,
          ("left_widths", "right_widths"), _triangular_spread,
          lambda p: torch.maximum(p["left_widths"].abs(), p["right_widths"].abs()),
          lambda v, k: (f"about {_n(v['centers'], k)} (from {_n(v['centers'] - abs(v['left_widths']), k)} "
                        f"to {_n(v['centers'] + abs(v['right_widths']), k)})")),
    Shape("trapezoidal", ("centers", "plateaus", "left_widths", "right_widths"), F.trapezoidal_log_memberships,
          ("plateaus", "left_widths", "right_widths"), _plateau_spread(gaussian=False), _plateau_scale,
          lambda v, k: (f"{_between(v, k)} (from {_n(v['centers'] - abs(v['plateaus']) - abs(v['left_widths']), k)}"
                        f" to {_n(v['centers'] + abs(v['plateaus']) + abs(v['right_widths']), k)})")),
    Shape("bell", ("centers", "sigmas", "slopes"), F.bell_log_memberships, ("sigmas", "slopes"), _bell_spread,
          lambda p: p["sigmas"].abs(),
          lambda v, k: f"about {_n(v['centers'], k)} (±{_n(abs(v['sigmas']), k)})"),
    Shape("sigmoid", ("centers", "slopes"), F.sigmoid_log_memberships, (), _sigmoid_spread,
          lambda p: 1 / p["slopes"].abs(),
          lambda v, k: f"{'above' if v['slopes'] >= 0 else 'below'} {_n(v['centers'], k)} "
                       f"(slope {_n(v['slopes'], k)})"),
    Shape("two_sided_gaussian", ("centers", "plateaus", "left_widths", "right_widths"),
          F.two_sided_gaussian_log_memberships, ("plateaus", "left_widths", "right_widths"),
          _plateau_spread(gaussian=True), _plateau_scale,
          lambda v, k: f"{_between(v, k)} (±{_n(abs(v['left_widths']), k)} / ±{_n(abs(v['right_widths']), k)})"),
)}


def _counts(in_features: int, n_mfs: int | Sequence[int], name: str = "n_mfs") -> tuple[int, ...]:
    """``n_mfs`` as one count per input, each an integer >= 1."""
    counts = (n_mfs,) * in_features if isinstance(n_mfs, int) and not isinstance(n_mfs, bool) else tuple(n_mfs)
    if len(counts) != in_features or not all(isinstance(m, int) and not isinstance(m, bool) and m >= 1
                                             for m in counts):
        raise ValueError(f"{name} must be an integer >= 1 or a sequence of {in_features} such integers (one per "
                         f"input), got {n_mfs!r}")
    return counts


class MembershipFunctions(nn.Module):
    r"""Fuzzy sets of one shape (:data:`SHAPES`) on each of ``in_features`` inputs, returning **log**-memberships.

    Input ``i`` has ``n_mfs[i]`` sets; with counts that differ the parameters are ``(N, max(n_mfs))`` and input
    ``i`` uses its first ``n_mfs[i]`` (the rest repeat its last set, are never used and get no gradient).  A
    per-rule rule base uses ``n_mfs = R``: set ``r`` of every input belongs to rule ``r``.

    Lengths (widths, plateaus, bell slopes) are used as ``|value| + eps`` (``eps`` from ``torch.finfo``): positive
    whatever an optimizer does, and, unlike a clamp, with the gradient of the value itself where it is positive.
    Every log-membership is finite for finite inputs, also outside a triangle's or trapezoid's support
    (:func:`~fuzzytorch.nn.functional.compact_log`).

    Args:
        in_features: number of inputs ``N``.
        n_mfs: sets per input, an integer or one per input.
        shape: a name of :data:`SHAPES`: ``"gaussian"``, ``"triangular"``, ``"trapezoidal"``, ``"bell"``,
            ``"sigmoid"``, ``"two_sided_gaussian"``.
        learners: number ``L`` of independent systems held by the layer (a leading dim on every parameter);
            ``None`` for a single system without that dim.
        ranges: ``[(low, high)] * N``: the sets spread evenly over each range, neighbours crossing at membership
            1/2.  Used for the parameters not given in ``params``; default ``(-1, 1)`` for every input.
        params: initial values by parameter name (``shape.parameters``), each ``(N, S)`` or ``(L, N, S)``, or, for
            sets per input that differ, a list of ``N`` sequences of ``n_mfs[i]`` values.
        center_jitter: each learner's initial centres move by a uniform amount in ``[-j, j]`` times the smallest
            gap between neighbouring centres of that input (the set's extent for a single set), ``0 <= j < 0.5``,
            so that the ``L`` systems start apart and the sets keep their order; 0 (default): all start alike.
        generator: the ``torch.Generator`` of the jitter (drawn on the CPU in float64, so a seed gives the same
            centres for every dtype and device); default: torch's global one.

    Shape:
        - Input: ``(*, N)``, or ``(L, *, N)`` with learners; ``(1, *, N)`` or ``(N,)`` gives the same input to every
          learner.
        - Output: ``(*, N, S)`` log-memberships, or ``(L, *, N, S)``, ``S = max(n_mfs)``.

    Examples::

        >>> tri = MembershipFunctions(2, (3, 5), "triangular", ranges=[(-1.0, 1.0), (0.0, 4.0)])
        >>> tri(torch.zeros(7, 2)).shape
        torch.Size([7, 2, 5])
        >>> tri.memberships(torch.tensor([0.5, 1.0]))[1].detach().round(decimals=3)  # 1 at its centre, 0 elsewhere
        tensor([0., 1., 0., 0., 0.])
    """

    def __init__(
        self,
        in_features: int,
        n_mfs: int | Sequence[int],
        shape: str = "gaussian",
        *,
        learners: int | None = None,
        ranges: Sequence[tuple[float, float]] | None = None,
        params: Mapping[str, Tensor | Sequence] | None = None,
        center_jitter: float = 0.0,
        generator: torch.Generator | None = None,
        device: torch.device | str | None = None,
        dtype: torch.dtype | None = None,
    ) -> None:
        super().__init__()
        if not isinstance(in_features, int) or isinstance(in_features, bool) or in_features < 1:
            raise ValueError(f"in_features must be an integer >= 1, got {in_features!r}")
        if shape not in SHAPES:
            raise ValueError(f"membership must be one of {tuple(SHAPES)}, got {shape!r}")
        counts = _counts(in_features, n_mfs)
        check_learners(learners)
        if not (isinstance(center_jitter, int | float) and 0.0 <= center_jitter < 0.5):
            raise ValueError(f"center_jitter must be in [0, 0.5) (a fraction of the gap between centres), got "
                             f"{center_jitter!r}")
        self.shape = SHAPES[shape]
        self.in_features = in_features
        self.n_mfs = n_mfs if isinstance(n_mfs, int) else (counts[0] if len(set(counts)) == 1 else counts)
        self.counts = counts
        self.learners = learners
        factory = {"device": device, "dtype": dtype or torch.get_default_dtype()}
        params = dict(params or {})
        unknown = set(params) - set(self.shape.parameters)
        if unknown:
            raise ValueError(f"membership={shape!r} has parameters {self.shape.parameters}, got {sorted(unknown)}")

        initial = self._initial_values(ranges, factory["dtype"])
        trailing = (in_features, max(counts))
        for name in self.shape.parameters:
            value = initial[name] if params.get(name) is None else self._given(name, params[name], factory["dtype"])
            initial[name] = expand_to_learners(value, learners, trailing, name)
        if center_jitter > 0:
            initial["centers"] = self._jittered(initial, center_jitter, generator)
        for name in self.shape.parameters:
            value = initial[name].to(**factory)
            # Kept (not saved in state_dict) so that reset_parameters() can restore the constructor's values.
            self.register_buffer(f"_initial_{name}", value, persistent=False)
            self.register_parameter(name, nn.Parameter(torch.empty_like(value)))
        self.reset_parameters()

    def _initial_values(self, ranges: Sequence[tuple[float, float]] | None, dtype: torch.dtype) -> dict[str, Tensor]:
        if ranges is None:
            ranges = [(-1.0, 1.0)] * self.in_features
        if len(ranges) != self.in_features:
            raise ValueError(f"ranges must give one (low, high) per input ({self.in_features}), got {len(ranges)}")
        per_input = []
        for i, bounds in enumerate(ranges):
            low, high = (float(b) for b in bounds)
            if not (math.isfinite(low) and math.isfinite(high) and high > low):
                raise ValueError(f"ranges[{i}] must be finite with low < high, got {tuple(bounds)}")
            per_input.append(self.shape.spread(low, high, self.counts[i], dtype))
        return {name: torch.stack([_pad(p[name], max(self.counts)) for p in per_input])
                for name in self.shape.parameters}

    def _given(self, name: str, value: Tensor | Sequence, dtype: torch.dtype) -> Tensor:
        if not torch.is_tensor(value) and len(set(self.counts)) > 1 and len(value) == self.in_features and all(
                not torch.is_tensor(v) and len(v) == m for v, m in zip(value, self.counts, strict=True)):
            value = torch.stack([_pad(torch.as_tensor(v, dtype=dtype), max(self.counts)) for v in value])
        value = torch.as_tensor(value, dtype=dtype).detach()
        if not bool(torch.isfinite(value).all()):
            raise ValueError(f"{name} must be finite, got {value}")
        if name in self.shape.lengths and name != "plateaus" and not bool((value > 0).all()):
            raise ValueError(f"{name} must all be > 0")
        if name == "plateaus" and not bool((value >= 0).all()):
            raise ValueError("plateaus must all be >= 0")
        return value

    def _jittered(self, initial: Mapping[str, Tensor], jitter: float, generator: torch.Generator | None) -> Tensor:
        """The centres ``(*, N, S)`` each moved by ``U(-jitter, jitter)`` times its input's smallest gap between
        neighbouring centres (the set's extent when the input has one set): with ``jitter < 0.5`` no two sets swap."""
        centers = initial["centers"].detach().cpu().double()
        scale = self.shape.scale({k: v.detach().cpu().double() for k, v in initial.items()})
        gaps = []
        for i, m in enumerate(self.counts):
            real = centers[..., i, :m]
            gaps.append(real.sort(-1).values.diff(dim=-1).min(-1, keepdim=True).values if m > 1
                        else scale[..., i, :1])
        noise = torch.rand(centers.shape, generator=generator, dtype=torch.float64) * 2 - 1
        return centers + jitter * torch.stack(gaps, dim=-2) * noise

    def reset_parameters(self) -> None:
        """Restore the parameters given at construction (or spread over ``ranges``)."""
        with torch.no_grad():
            for name in self.shape.parameters:
                getattr(self, name).copy_(getattr(self, f"_initial_{name}"))

    def parameter_values(self) -> dict[str, Tensor]:
        """The shape's parameters by name, in ``shape.parameters`` order."""
        return {name: getattr(self, name) for name in self.shape.parameters}

    def input_box(self) -> tuple[Tensor, Tensor]:
        """Per input, ``(low, high)`` ``(*, N)`` beyond which no set changes: ``1 / sqrt(eps)`` extents beyond the
        outermost centres, where each log-membership is still exact (float32: ~2,900 widths).  Detached."""
        with torch.no_grad():
            values = self.parameter_values()
            reach = self.shape.scale(values) / math.sqrt(torch.finfo(values["centers"].dtype).eps)
            return (values["centers"] - reach).amin(-1), (values["centers"] + reach).amax(-1)

    def forward(self, x: Tensor) -> Tensor:
        """Log-memberships of every input in every set, shape ``(..., N, S)``."""
        check_input(x, self.learners, self.in_features, type(self).__name__)
        x = shared_input(x, self.learners)
        views = [view_for_input(p, self.learners, x) for p in self.parameter_values().values()]
        return self.shape.log_memberships(x, *views)

    def memberships(self, x: Tensor) -> Tensor:
        """Membership values, ``exp`` of :meth:`forward`."""
        return self(x).exp()

    def extra_repr(self) -> str:
        learners = f", learners={self.learners}" if self.learners is not None else ""
        return f"{self.shape.name}, in_features={self.in_features}, n_mfs={self.n_mfs}{learners}"


def _pad(values: Tensor, size: int) -> Tensor:
    """``(m,)`` -> ``(size,)``, repeating the last value (sets that an input with fewer sets never uses)."""
    return torch.cat([values, values[-1:].expand(size - values.shape[0])])


class GaussianMF(MembershipFunctions):
    r"""``n_mfs`` Gaussian membership functions on each of ``in_features`` inputs.

    .. math:: \mu_{ij}(x_i) = \exp\left(-\left(\frac{x_i - m_{ij}}{\sigma_{ij}}\right)^2\right)   \quad \text{eq. (10)}

    The layer returns **log**-memberships, ``-((x - m) / s)^2``, so that rule bases can combine them in the log
    domain and never underflow.  The width used is ``s = |sigma| + eps`` (``eps`` from ``torch.finfo``): it stays
    positive whatever an optimizer does to ``sigma`` and, unlike a clamp, keeps the paper's gradient (28) for
    ``sigma > 0``.

    Args:
        in_features: number of inputs ``N``.
        n_mfs: membership functions per input ``M`` (or one count per input, see :class:`MembershipFunctions`).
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

    centers: nn.Parameter
    sigmas: nn.Parameter

    def __init__(
        self,
        in_features: int,
        n_mfs: int | Sequence[int],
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
        super().__init__(in_features, n_mfs, "gaussian", learners=learners, ranges=ranges,
                         params={"centers": centers, "sigmas": sigmas}, center_jitter=center_jitter,
                         generator=generator, device=device, dtype=dtype)

    @property
    def widths(self) -> Tensor:
        """The widths actually used, ``|sigma| + eps`` (always > 0)."""
        return F.positive(self.sigmas)

    def extra_repr(self) -> str:
        learners = f", learners={self.learners}" if self.learners is not None else ""
        return f"in_features={self.in_features}, n_mfs={self.n_mfs}{learners}"
