"""What a fuzzy agent sees of a game: which observations, and the initial sets on each, from the game's
observation space (:class:`~fuzzytorch.games.protocol.Box`: names and ranges) and the method's settings.

Every input gets ``n_mfs`` Gaussian sets evenly spread over its range, each as wide as ``overlap`` × the spacing
(:func:`even_sets`); the range is the space's typical range (its bounds where no typical range is given), or the
method's own for that observation name (``ranges``).  Besides the observations, a game may offer *angle
inputs*: an angle the agent sees as ``atan2(sin, cos)`` of two observations (Pendulum's ``theta`` from
``sin_theta`` and ``cos_theta``), over ``[-π, π]``, mirrored where its sine is::

    >>> from fuzzytorch.games.protocol import Box
    >>> space = Box(("x", "v"), (-1.2, -0.07), (0.6, 0.07))
    >>> inputs = fuzzy_inputs(space, n_mfs=3, overlap=0.75)
    >>> inputs.names, [round(c, 4) for c in inputs.centers[0].tolist()], round(float(inputs.sigmas[0, 0]), 4)
    (('x', 'v'), [-1.2, -0.3, 0.6], 0.675)
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor


def even_sets(low: float, high: float, n_mfs: int, overlap: float) -> tuple[Tensor, Tensor]:
    """``n_mfs`` centres evenly spaced from ``low`` to ``high`` (float64), each set's width ``σ = overlap ×`` the
    spacing ``(high − low) / (n_mfs − 1)``."""
    centers = torch.linspace(low, high, n_mfs, dtype=torch.float64)
    return centers, torch.full((n_mfs,), overlap * (high - low) / (n_mfs - 1), dtype=torch.float64)


@dataclass(frozen=True, eq=False)
class FuzzyInputs:
    """The inputs of a fuzzy agent: observation names and positions, initial sets, and the mirror's flags.

    Attributes:
        names: the observations the agent sees, in order.
        index: their positions in the game's observation vector.
        centers, sigmas: the initial sets, ``(len(names), n_mfs)`` float64 (``n_mfs`` the largest count; an
            input with fewer sets repeats its last one, unused).
        mirrored: per input, whether the game's mirror symmetry flips its sign (None: the game has none).
        counts: the sets of each input (default: ``n_mfs`` on every input).
        angles: per input, None (the observation at ``index``) or the positions ``(sin, cos)`` of two observations
            whose angle ``atan2(sin, cos)`` the input is (None for all: observations only).
    """

    names: tuple[str, ...]
    index: tuple[int, ...]
    centers: Tensor
    sigmas: Tensor
    mirrored: tuple[bool, ...] | None = None
    counts: tuple[int, ...] | None = None
    angles: tuple[tuple[int, int] | None, ...] | None = None

    def __post_init__(self) -> None:
        n = len(self.names)
        if self.counts is None:
            object.__setattr__(self, "counts", (int(self.centers.shape[1]),) * n)
        if len(self.counts) != n or max(self.counts) != self.centers.shape[1]:
            raise ValueError(f"FuzzyInputs.counts needs one count per name ({n}), the largest the sets' "
                             f"{self.centers.shape[1]}, got {self.counts}")
        if len(self.index) != n or tuple(self.centers.shape[:1]) != (n,) or self.sigmas.shape != self.centers.shape:
            raise ValueError(f"FuzzyInputs needs one index and one row of centres and widths per name ({n}), got "
                             f"{len(self.index)} and {tuple(self.centers.shape)} / {tuple(self.sigmas.shape)}")
        if self.mirrored is not None and len(self.mirrored) != n:
            raise ValueError(f"FuzzyInputs.mirrored needs one flag per name ({n}), got {len(self.mirrored)}")
        if self.angles is not None and len(self.angles) != n:
            raise ValueError(f"FuzzyInputs.angles needs one entry per name ({n}), got {len(self.angles)}")

    @property
    def n_mfs(self) -> int | tuple[int, ...]:
        """The sets per input: one integer where every input has as many, else :attr:`counts`."""
        return self.counts[0] if len(set(self.counts)) == 1 else self.counts

    def __call__(self, obs: Tensor) -> Tensor:
        """The agent's inputs ``(…, len(names))`` of observations ``(…, n_obs)`` (a slice where they are adjacent
        observations; an angle input is ``atan2(obs[sin], obs[cos])``)."""
        if self.angles is not None and any(a is not None for a in self.angles):
            return torch.stack([obs[..., i] if a is None else torch.atan2(obs[..., a[0]], obs[..., a[1]])
                                for i, a in zip(self.index, self.angles, strict=True)], dim=-1)
        first = self.index[0]
        if self.index == tuple(range(first, first + len(self.index))):
            return obs[..., first:first + len(self.index)]
        return obs[..., list(self.index)]


def input_names(space) -> tuple[str, ...]:
    """The inputs a fuzzy agent may see on the observation ``space``: its observations, then its angles."""
    return (*space.names, *(angle[0] for angle in getattr(space, "angles", ())))


def fuzzy_inputs(space, names: Sequence[str] | None = None, n_mfs: int | Sequence[int] = 3, overlap: float = 0.75,
                 ranges: Mapping[str, Sequence[float]] | None = None,
                 mirrored: Sequence[bool] | None = None) -> FuzzyInputs:
    """The inputs of a fuzzy agent over the observations ``names`` (default: all) of ``space``.

    Args:
        space: the role's observation space (a :class:`~fuzzytorch.games.protocol.Box`).
        names: the observations to see, by name.
        n_mfs: sets per input, one integer or one per name; overlap: each set's width as a fraction of the
            spacing of the centres.
        ranges: ``{name: (low, high)}`` spans that replace the space's ranges for those observations.
        mirrored: per observation of the space, whether the game's mirror symmetry flips it.

    An angle of the space (``space.angles``, e.g. Pendulum's ``theta``) may be named among ``names``: that input is
    ``atan2(sin, cos)`` of its two observations, over ``[-π, π]`` (or ``ranges``), mirrored where its sine is.

    Raises:
        ValueError: an unknown observation name, a range that is not ``low < high``, or ``n_mfs`` counts that are
            not one per name.
    """
    angles = {name: (sin, cos) for name, sin, cos in getattr(space, "angles", ())}
    known = input_names(space)
    names = tuple(space.names if names is None else names)
    spans = dict(zip(space.names, space.ranges(), strict=True)) if names else {}
    spans.update({name: (-math.pi, math.pi) for name in angles})
    for name, span in (ranges or {}).items():
        if name not in known:
            raise ValueError(f"method.ranges names inputs of {list(known)}, got {name!r}")
        low, high = (float(v) for v in span)
        if not low < high:
            raise ValueError(f"method.ranges.{name} must be [low, high] with low < high, got {list(span)}")
        spans[name] = (low, high)
    unknown = [name for name in names if name not in known]
    if unknown or not names:
        raise ValueError(f"the inputs must be observations of {list(known)}, got {list(names)}")
    position = {name: i for i, name in enumerate(space.names)}
    # an angle input's position is its sine's (the mirror's flag is the sine's)
    index = tuple(position[angles[name][0]] if name in angles else position[name] for name in names)
    counts = (n_mfs,) * len(names) if isinstance(n_mfs, int) else tuple(int(m) for m in n_mfs)
    if len(counts) != len(names):
        raise ValueError(f"method.n_mfs has one count per input: {len(names)} for the inputs {list(names)}, got "
                         f"{list(n_mfs)}")
    sets = [even_sets(*spans[name], m, overlap) for name, m in zip(names, counts, strict=True)]
    size = max(counts)
    centers, sigmas = (torch.stack([_pad(t[k], size) for t in sets]) for k in (0, 1))
    flags = None if mirrored is None else tuple(bool(mirrored[i]) for i in index)
    pairs = tuple((position[angles[n][0]], position[angles[n][1]]) if n in angles else None for n in names)
    return FuzzyInputs(names, index, centers, sigmas, flags, counts,
                       pairs if any(p is not None for p in pairs) else None)


def _pad(values: Tensor, size: int) -> Tensor:
    """``(m,)`` -> ``(size,)``, repeating the last value (sets an input with fewer sets does not use)."""
    return torch.cat([values, values[-1:].expand(size - values.shape[0])])
