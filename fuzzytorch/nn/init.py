"""Fuzzy sets and consequents from data: k-means, fuzzy c-means, widths from each cluster's spread, grid sets at the
data's quantiles, and ridge least-squares consequents.

Every function is plain torch on the device and dtype of ``x``.  The clustering functions take ``learners=L`` and
return a leading dim ``L``: learner ``l`` starts from the seed ``seed + l`` (:func:`fuzzytorch.rng.learner_keys`,
stream :data:`fuzzytorch.rng.KMEANS_INIT`), so it gets exactly the clusters a single run with that seed gets, and
all ``L`` runs are one batch.  The data ``x`` is ``(B, N)`` (shared by every learner) or ``(L, B, N)`` (each
learner its own, e.g. a bootstrap sample).

A per-rule TSK with ``R`` rules takes the clusters as its sets, rule ``r`` on cluster ``r``: the layer's centres
and widths are ``(L, N, R)``, the transpose of :attr:`Clusters.centers` ``(L, R, N)``::

    >>> x = torch.randn(200, 4)
    >>> clusters = kmeans(x, 8, learners=3, seed=0)
    >>> clusters.centers.shape, clusters.memberships.shape
    (torch.Size([3, 8, 4]), torch.Size([3, 200, 8]))
    >>> sigmas = cluster_sigmas(x, clusters.centers, clusters.memberships)
    >>> centers_for_layer, sigmas_for_layer = clusters.centers.mT, sigmas.mT  # (3, 4, 8)

The Gaussian sets of :mod:`fuzzytorch.nn` are ``exp(-((x - m) / s)²)``, so a cluster of standard deviation ``d``
on an input gets the width ``s = √2 · d``: its set is that cluster's normal density, scaled to a peak of one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import torch
from torch import Tensor

from .. import rng
from ._learners import check_learners


class Clusters(NamedTuple):
    """The result of :func:`kmeans` or :func:`fuzzy_cmeans` (without learners, no leading ``L``)."""

    centers: Tensor  # (L, k, N)
    memberships: Tensor  # (L, B, k): one-hot for k-means, fuzzy for c-means; every row sums to one
    inertia: Tensor  # (L,): k-means: Σ squared distance to the nearest centre; c-means: Σ u^m · squared distance
    n_iter: int  # the iterations run (the last learner to converge decides)


def kmeans_plusplus(x: Tensor, k: int, *, learners: int | None = None, seed: int = 0) -> Tensor:
    """k-means++ starting centres (Arthur & Vassilvitskii 2007): the first a uniform draw of the data, each next one
    a draw weighted by the squared distance to the nearest centre so far.

    Args:
        x: data ``(B, N)``, or ``(L, B, N)`` with learners.
        k: number of centres, ``1 <= k <= B``.
        learners: ``L`` independent starts (learner ``l`` from the seed ``seed + l``), or ``None``.
        seed: the seed of the first (or only) learner.

    Returns:
        Centres ``(L, k, N)`` (``(k, N)`` without learners), rows of ``x``.
    """
    x3, n_learners = _batched(x, k, learners)
    u = _start_uniforms(seed, n_learners, k, x3)
    return _unbatched(_plusplus(x3, k, u), learners)


def kmeans(x: Tensor, k: int, *, learners: int | None = None, seed: int = 0, init: Tensor | None = None,
           max_iter: int = 100, tol: float = 1e-4) -> Clusters:
    """Lloyd's k-means from a k-means++ start (or ``init``), every learner at once.

    Converged when no label changes or the squared centre shift is at most ``tol`` times the data's mean variance
    (scikit-learn's rule); an empty cluster keeps its centre.

    Args:
        x: data ``(B, N)``, or ``(L, B, N)`` with learners.
        k: number of clusters, ``1 <= k <= B``.
        learners: ``L`` independent runs (learner ``l`` starts from the seed ``seed + l``), or ``None``.
        seed: the seed of the first (or only) learner's k-means++ start.
        init: starting centres ``(k, N)`` or ``(L, k, N)`` in place of k-means++.
        max_iter: at most this many Lloyd iterations (>= 1).
        tol: relative tolerance on the centre shift (>= 0).

    Returns:
        :class:`Clusters` with one-hot memberships and the final inertia, from labels of the final centres.

    Examples::

        >>> x = torch.cat([torch.randn(50, 2) - 4, torch.randn(50, 2) + 4])
        >>> kmeans(x, 2, seed=0).centers.abs().round()
        tensor([[4., 4.],
                [4., 4.]])
    """
    x3, centers, tol_abs = _start(x, k, learners, seed, init, max_iter, tol)
    labels = None
    n_iter = 0
    for n_iter in range(1, max_iter + 1):  # noqa: B007 - n_iter is reported
        new_labels = _squared_distances(x3, centers).argmin(-1)
        onehot = torch.nn.functional.one_hot(new_labels, k).to(x3.dtype)  # (L, B, k)
        counts = onehot.sum(1).unsqueeze(-1)  # (L, k, 1)
        means = onehot.mT @ x3 / counts.clamp_min(1)
        new_centers = torch.where(counts > 0, means, centers)  # an empty cluster keeps its centre
        shift = (new_centers - centers).pow(2).sum((1, 2))
        centers = new_centers
        same = labels is not None and bool((new_labels == labels).all())
        labels = new_labels
        if same or bool((shift <= tol_abs).all()):
            break
    d2 = _squared_distances(x3, centers)
    inertia, labels = d2.min(-1)
    memberships = torch.nn.functional.one_hot(labels, k).to(x3.dtype)
    return Clusters(_unbatched(centers, learners), _unbatched(memberships, learners),
                    _unbatched(inertia.sum(-1), learners), n_iter)


def fuzzy_cmeans(x: Tensor, k: int, *, learners: int | None = None, seed: int = 0, init: Tensor | None = None,
                 fuzzifier: float = 2.0, max_iter: int = 100, tol: float = 1e-4) -> Clusters:
    r"""Fuzzy c-means (Bezdek 1981) from a k-means++ start (or ``init``), every learner at once.

    Memberships :math:`u_{bk} \propto d_{bk}^{-2/(m-1)}`, normalised over the clusters (computed as a softmax of
    log-distances, so a point on a centre gets membership one there, never 0/0), and centres the
    :math:`u^m`-weighted means, alternated until the squared centre shift is at most ``tol`` times the data's mean
    variance.

    Args:
        x: data ``(B, N)``, or ``(L, B, N)`` with learners.
        k: number of clusters, ``1 <= k <= B``.
        learners, seed, init, max_iter, tol: as for :func:`kmeans`.
        fuzzifier: the exponent ``m > 1`` (2 is usual; towards 1 the memberships become k-means' one-hot ones).

    Returns:
        :class:`Clusters`; ``memberships`` ``(L, B, k)`` sum to one over the clusters; ``inertia`` is the objective
        :math:`\sum_{b,k} u_{bk}^m d_{bk}^2`.
    """
    if not fuzzifier > 1:
        raise ValueError(f"fuzzifier must be > 1, got {fuzzifier!r}")
    x3, centers, tol_abs = _start(x, k, learners, seed, init, max_iter, tol)
    tiny = torch.finfo(x3.dtype).tiny
    n_iter = 0
    for n_iter in range(1, max_iter + 1):  # noqa: B007 - n_iter is reported
        weights = _fuzzy_memberships(x3, centers, fuzzifier, tiny).pow(fuzzifier)  # (L, B, k)
        new_centers = weights.mT @ x3 / weights.sum(1).unsqueeze(-1)
        shift = (new_centers - centers).pow(2).sum((1, 2))
        centers = new_centers
        if bool((shift <= tol_abs).all()):
            break
    memberships = _fuzzy_memberships(x3, centers, fuzzifier, tiny)
    objective = (memberships.pow(fuzzifier) * _squared_distances(x3, centers)).sum((1, 2))
    return Clusters(_unbatched(centers, learners), _unbatched(memberships, learners),
                    _unbatched(objective, learners), n_iter)


def cluster_sigmas(x: Tensor, centers: Tensor, memberships: Tensor, *, fuzzifier: float = 1.0, scale: float = 1.0,
                   min_sigma: float = 0.05) -> Tensor:
    r"""Gaussian widths from each cluster's spread on each input: :math:`s_{kj} = \text{scale} \cdot \sqrt{2}\,
    d_{kj}`, with :math:`d_{kj}^2 = \sum_b w_{bk} (x_{bj} - c_{kj})^2 / \sum_b w_{bk}` and weights
    :math:`w = u^{\text{fuzzifier}}` (1 for k-means' one-hot memberships; c-means' ``m`` for its own).

    Args:
        x: data ``(B, N)`` or ``(L, B, N)``.
        centers: ``(k, N)`` or ``(L, k, N)``.
        memberships: ``(B, k)`` or ``(L, B, k)``.
        fuzzifier: exponent on the memberships (>= 1).
        scale: factor on every width (> 0); a float, or a tensor that broadcasts against the widths (``(L, 1, 1)``:
            one per learner).
        min_sigma: the smallest width, as a fraction of each input's standard deviation over ``x`` (>= 0): a
            cluster of one point, or an empty one, gets this width rather than zero.

    Returns:
        Widths shaped like ``centers``.
    """
    if not fuzzifier >= 1:
        raise ValueError(f"fuzzifier must be >= 1, got {fuzzifier!r}")
    if not bool((torch.as_tensor(scale) > 0).all()):
        raise ValueError(f"scale must be > 0, got {scale!r}")
    if not min_sigma >= 0:
        raise ValueError(f"min_sigma must be >= 0, got {min_sigma!r}")
    weights = memberships.pow(fuzzifier)
    d2 = (x.unsqueeze(-2) - centers.unsqueeze(-3)).pow(2)  # (L, B, k, N)
    variance = (weights.unsqueeze(-1) * d2).sum(-3) / weights.sum(-2).unsqueeze(-1).clamp_min(
        torch.finfo(x.dtype).tiny)
    floor = min_sigma * x.std(-2, correction=0, keepdim=True) + torch.finfo(x.dtype).eps
    return torch.maximum(scale * (2 * variance).sqrt(), floor)


def quantile_sets(x: Tensor, n_mfs: int | Sequence[int], *, min_sigma: float = 0.05
                  ) -> tuple[Tensor, Tensor] | tuple[list[Tensor], list[Tensor]]:
    r"""Grid sets at the data's quantiles: on input ``j`` with ``M_j`` sets, the centres are the quantiles
    ``0, 1/(M_j - 1), …, 1`` of ``x[:, j]`` (the median for one set) and each width makes a set cross its
    neighbours at membership 0.5 (:math:`s = g / (2\sqrt{\ln 2})` for the mean gap ``g`` to its neighbours; one set:
    ``√2 ×`` the input's standard deviation).

    Args:
        x: data ``(B, N)``.
        n_mfs: sets per input, one integer for every input or one per input.
        min_sigma: the smallest width, as a fraction of each input's standard deviation (>= 0): repeated quantiles
            of a discrete input do not give zero widths.

    Returns:
        ``(centers, sigmas)``: two ``(N, M)`` tensors for one integer ``n_mfs``, or two lists of ``N`` tensors
        ``(M_j,)`` for per-input counts.

    Examples::

        >>> centers, sigmas = quantile_sets(torch.arange(101.0).unsqueeze(-1), 3)
        >>> centers
        tensor([[  0.,  50., 100.]])
    """
    if x.dim() != 2:
        raise ValueError(f"x must have shape (B, N), got {tuple(x.shape)}")
    counts = [n_mfs] * x.shape[1] if isinstance(n_mfs, int) else list(n_mfs)
    if len(counts) != x.shape[1] or any(not isinstance(m, int) or isinstance(m, bool) or m < 1 for m in counts):
        raise ValueError(f"n_mfs must be an integer >= 1 or {x.shape[1]} such integers (one per input), got {n_mfs!r}")
    std = x.std(0, correction=0)
    floor = min_sigma * std + torch.finfo(x.dtype).eps
    centers, sigmas = [], []
    for j, m in enumerate(counts):  # a loop over inputs, each with its own number of sets
        if m == 1:
            c = x[:, j].median().reshape(1)
            s = math.sqrt(2) * std[j].reshape(1)
        else:
            c = torch.quantile(x[:, j], torch.linspace(0, 1, m, dtype=x.dtype, device=x.device))
            gaps = c.diff()
            mean_gap = torch.cat([gaps[:1], (gaps[1:] + gaps[:-1]) / 2, gaps[-1:]])
            s = mean_gap / (2 * math.sqrt(math.log(2)))
        centers.append(c)
        sigmas.append(torch.maximum(s, floor[j]))
    if isinstance(n_mfs, int):
        return torch.stack(centers), torch.stack(sigmas)
    return centers, sigmas


def lstsq_consequents(firing: Tensor, y: Tensor, x: Tensor | None = None, *, order: int = 1,
                      ridge: float = 1e-3) -> Tensor:
    r"""Consequents that minimise :math:`\|\Phi\theta - y\|^2 + \lambda\|\theta\|^2` for fixed firing strengths
    (the least-squares half of ANFIS' hybrid learning, with a ridge so that it never fails).

    For first order the design matrix has the columns :math:`\bar w_r(x)\,[x, 1]` (``R (N + 1)`` columns), for zero
    order :math:`\bar w_r(x)`.  The normal equations :math:`(\Phi^\top\Phi + \lambda I)\theta = \Phi^\top y` are
    solved in float64 by ``torch.linalg.solve``: with ``ridge > 0`` the matrix is positive definite, so rules that no
    sample fires, duplicated rules or fewer samples than columns give finite consequents (no NaN).

    Args:
        firing: normalised firing strengths ``(B, R)`` or ``(L, B, R)``.
        y: targets ``(B, O)`` or ``(L, B, O)``.
        x: inputs ``(B, N)`` or ``(L, B, N)``; needed for ``order=1``.
        order: 0 or 1.
        ridge: ``λ > 0``.

    Returns:
        Consequents ``(L?, R, O)`` (order 0) or ``(L?, R, O, N + 1)`` with the bias last (order 1), in the dtype of
        ``firing``: the layout of :class:`fuzzytorch.nn.TSK`'s ``consequents``.

    Examples::

        >>> x = torch.randn(100, 2)
        >>> firing = torch.softmax(torch.randn(100, 4), -1)
        >>> theta = lstsq_consequents(firing, x @ torch.tensor([[1.0], [-2.0]]) + 0.5, x, ridge=1e-9)
        >>> theta[0].round(decimals=3)  # every rule recovers the linear target
        tensor([[ 1.0000, -2.0000,  0.5000]])
    """
    if order not in (0, 1):
        raise ValueError(f"order must be 0 or 1, got {order!r}")
    if not ridge > 0:
        raise ValueError(f"ridge must be > 0 (it keeps the normal equations solvable), got {ridge!r}")
    if order == 1 and x is None:
        raise ValueError("order=1 needs the inputs x")
    if y.dim() < 2 or firing.dim() < 2 or y.shape[-2] != firing.shape[-2]:
        raise ValueError(f"firing (…, B, R) and y (…, B, O) must share B, got {tuple(firing.shape)} and "
                         f"{tuple(y.shape)}")
    wide = torch.float64
    phi = firing.to(wide)
    if order == 1:
        z = torch.cat([x.to(wide), torch.ones_like(x[..., :1], dtype=wide)], -1)  # (…, B, N + 1)
        phi = (phi.unsqueeze(-1) * z.unsqueeze(-2)).flatten(-2)  # (…, B, R (N + 1)), rule slowest
    gram = phi.mT @ phi
    gram = gram + ridge * torch.eye(gram.shape[-1], dtype=wide, device=gram.device)
    theta = torch.linalg.solve(gram, phi.mT @ y.to(wide))  # (…, P, O)
    n_rules = firing.shape[-1]
    if order == 1:
        theta = theta.unflatten(-2, (n_rules, -1)).transpose(-1, -2)  # (…, R, O, N + 1)
    return theta.to(firing.dtype)


# ---------------------------------------------------------------------------------------------- implementation
def _batched(x: Tensor, k: int, learners: int | None) -> tuple[Tensor, int]:
    """``x`` as ``(L or 1, B, N)`` after checking the arguments; and the number of runs."""
    check_learners(learners)
    n_learners = 1 if learners is None else learners
    if not (x.dim() == 2 or (x.dim() == 3 and learners is not None and x.shape[0] in (1, learners))):
        allowed = "(B, N)" if learners is None else f"(B, N) or ({learners}, B, N)"
        raise ValueError(f"x must have shape {allowed}, got {tuple(x.shape)}")
    if not x.is_floating_point():
        raise ValueError(f"x must be a floating-point tensor, got {x.dtype}")
    if not isinstance(k, int) or isinstance(k, bool) or not 1 <= k <= x.shape[-2]:
        raise ValueError(f"k must be an integer in [1, {x.shape[-2]}] (the number of samples), got {k!r}")
    return (x.unsqueeze(0) if x.dim() == 2 else x), n_learners


def _unbatched(t: Tensor, learners: int | None) -> Tensor:
    return t.squeeze(0) if learners is None else t


def _start_uniforms(seed: int, n_learners: int, k: int, like: Tensor) -> Tensor:
    """``(L, k)`` uniforms: learner ``l``'s are a pure function of ``seed + l`` (and the centre's index)."""
    keys = rng.learner_keys(seed, n_learners).unsqueeze(-1)
    return rng.uniform(keys, rng.KMEANS_INIT, torch.arange(k)).to(device=like.device, dtype=like.dtype)


def _plusplus(x3: Tensor, k: int, u: Tensor) -> Tensor:
    """k-means++ on ``x3`` ``(L or 1, B, N)`` with the uniforms ``u`` ``(L, k)``: ``(L, k, N)``."""
    n_learners, (n_samples, n_inputs) = u.shape[0], x3.shape[-2:]
    data = x3.expand(n_learners, n_samples, n_inputs)

    def pick(index: Tensor) -> Tensor:  # (L,) sample indices -> (L, 1, N)
        return data.gather(1, index.view(-1, 1, 1).expand(-1, 1, n_inputs))

    chosen = [pick((u[:, 0] * n_samples).long().clamp_max(n_samples - 1))]
    nearest = _squared_distances(x3, chosen[0]).squeeze(-1)  # (L, B)
    for j in range(1, k):  # each centre depends on the ones before it
        cdf = nearest.cumsum(-1)
        index = torch.searchsorted(cdf, (u[:, j] * cdf[:, -1]).unsqueeze(-1)).squeeze(-1).clamp_max(n_samples - 1)
        chosen.append(pick(index))
        nearest = torch.minimum(nearest, _squared_distances(x3, chosen[-1]).squeeze(-1))
    return torch.cat(chosen, 1)


def _start(x: Tensor, k: int, learners: int | None, seed: int, init: Tensor | None, max_iter: int, tol: float
           ) -> tuple[Tensor, Tensor, float]:
    """Checked data ``(L or 1, B, N)``, the starting centres ``(L, k, N)`` and the absolute
    tolerance on the squared centre shift."""
    x3, n_learners = _batched(x, k, learners)
    if not isinstance(max_iter, int) or max_iter < 1:
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    if not tol >= 0:
        raise ValueError(f"tol must be >= 0, got {tol!r}")
    if init is None:
        centers = _plusplus(x3, k, _start_uniforms(seed, n_learners, k, x3))
    else:
        trailing = (k, x3.shape[-1])
        init = torch.as_tensor(init, dtype=x3.dtype, device=x3.device)
        if tuple(init.shape[-2:]) != trailing or init.dim() not in (2, 3) or (
                init.dim() == 3 and init.shape[0] != n_learners):
            raise ValueError(f"init must have shape {trailing} or ({n_learners}, *{trailing}), got {tuple(init.shape)}")
        centers = init.expand(n_learners, *trailing).clone()
    tol_abs = tol * float(x3.var(-2, unbiased=False).mean())
    return x3, centers, tol_abs


def _squared_distances(x3: Tensor, centers: Tensor) -> Tensor:
    """``(L, B, k)`` squared distances of ``x3`` ``(L or 1, B, N)`` to ``centers`` ``(L, k, N)`` (one matrix
    product; rounding can go below zero, hence the clamp)."""
    cross = x3 @ centers.mT
    return (x3.pow(2).sum(-1, keepdim=True) - 2 * cross + centers.pow(2).sum(-1).unsqueeze(-2)).clamp_min(0)


def _fuzzy_memberships(x3: Tensor, centers: Tensor, fuzzifier: float, tiny: float) -> Tensor:
    """c-means memberships ``∝ (d²)^(-1/(m-1))``, normalised by a softmax over the clusters."""
    return torch.softmax(-_squared_distances(x3, centers).clamp_min(tiny).log() / (fuzzifier - 1), -1)
