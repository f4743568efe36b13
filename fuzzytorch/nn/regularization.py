"""Regularisers of TSK training that PyTSK and highFIS offer: DropRule, uniform regularisation and weight decay on the
consequents.

Each hyper-parameter may be a tensor that broadcasts against the leading learner dim (``p`` of shape ``(L, 1, 1)``
for firing ``(L, B, R)``), so ``L`` systems trained as one batch can each use their own value.
"""

from __future__ import annotations

import torch
from torch import Tensor


def drop_rule_mask(shape: tuple[int, ...] | torch.Size, p: float | Tensor, *, generator: torch.Generator | None = None,
                   device: torch.device | str | None = None) -> Tensor:
    """A DropRule mask (as in PyTSK): each rule of each sample is kept with probability ``1 - p``.

    Pass it as ``TSK.forward(x, rule_mask=mask)`` during training only: the dropped rules leave the normalisation,
    so the others' normalised firing strengths still sum to one and no rescaling is needed.  One rule of every row
    (a uniform draw) is always kept, so no sample is left without a rule.

    Args:
        shape: ``(..., R)``, e.g. ``(L, B, R)``.
        p: drop probability in ``[0, 1)``; a float or a tensor broadcastable to ``shape`` (one per learner).
        generator: the ``torch.Generator`` of the draws (on ``device``); default: torch's global one.
        device: where the mask lives.

    Returns:
        A boolean mask of ``shape``; ``True`` keeps a rule.

    Examples::

        >>> mask = drop_rule_mask((4, 100, 16), 0.5, generator=torch.Generator().manual_seed(0))
        >>> bool(mask.any(-1).all()), round(mask.float().mean().item(), 1)
        (True, 0.5)
    """
    p = torch.as_tensor(p, device=device)
    if bool(((p < 0) | (p >= 1)).any()):
        raise ValueError(f"p (the DropRule probability) must be in [0, 1), got {p.tolist()}")
    u = torch.rand(shape, generator=generator, device=device)
    keep = u >= p
    keep_one = torch.nn.functional.one_hot(u.argmax(-1), shape[-1]).bool()  # the row's largest draw: kept if p < 1
    return keep | (keep_one & ~keep.any(-1, keepdim=True))


def uniform_regularization(firing: Tensor, dim: int = -2) -> Tensor:
    r"""Uniform regularisation (Cui, Wu & Huang 2020): the squared deviation of each rule's mean normalised firing
    strength over the batch from ``1 / R``, summed over the rules,

    .. math:: \mathrm{UR} = \sum_{r=1}^R \Big(\frac{1}{B} \sum_{b=1}^B \bar w_r(x_b) - \frac{1}{R}\Big)^2,

    zero when every rule carries an equal share of the batch, so that no rule dies and none takes over.

    Args:
        firing: normalised firing strengths ``(*, B, R)``, e.g. ``(L, B, R)``.
        dim: the batch dim to average over.

    Returns:
        ``(*)``: one penalty per learner (a scalar without learners).
    """
    n_rules = firing.shape[-1]
    return (firing.mean(dim) - 1.0 / n_rules).pow(2).sum(-1)


def consequent_l2(consequents: Tensor, order: int, *, include_bias: bool = False) -> Tensor:
    """Weight decay on the consequents: the sum of their squares per learner (the bias of a first-order rule left
    out unless ``include_bias``; a zero-order consequent is all bias, and is included).

    Args:
        consequents: ``(*, R, O)`` (order 0) or ``(*, R, O, N + 1)`` with the bias last (order 1).
        order: 0 or 1.
        include_bias: also penalise first-order biases.

    Returns:
        ``(*)``: one penalty per learner.
    """
    if order not in (0, 1):
        raise ValueError(f"order must be 0 or 1, got {order!r}")
    if order == 0:
        return consequents.pow(2).sum((-1, -2))
    coefficients = consequents if include_bias else consequents[..., :-1]
    return coefficients.pow(2).sum((-1, -2, -3))
