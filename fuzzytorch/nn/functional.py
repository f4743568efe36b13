"""The math of the fuzzy layers, written once: eqs. (10)–(14) and their closed-form gradients (25), (28), (29).

Every layer of :mod:`fuzzytorch.nn` runs these functions, the training engine compiles them inside agents, and
``torch.func`` and tests call them directly; nowhere else is a TSK computed.

- :func:`gaussian_log_memberships`: eq. (10) in the log domain.
- :func:`grid_log_firing`: the product t-norm of eq. (11) over a grid rule base, as a sum of logs.
- :func:`tsk`: the crisp output of a zero- or first-order TSK, eqs. (12)–(14) (differentiable: its backward is
  the closed form).
- :func:`tsk_output_and_gradients`: the output and ``∂y/∂φ`` of every parameter in one pass, eqs. (25), (28),
  (29), for learners that update a system every tick.

Shapes.  ``x`` is ``(*B, N)``; ``centers`` and ``sigmas`` ``(*P, N, M)``; ``consequents`` ``(*P, R, O)`` for a
zero-order system or ``(*P, R, O, N + 1)`` (coefficients, bias last) for first order, with ``R = M ** N`` rules
ordered first input slowest (:class:`~fuzzytorch.nn.GridRuleBase`); ``*P`` broadcasts against ``*B`` (a layer
with ``L`` learners has ``*P = (L, 1, …)`` for inputs ``(L, *, N)``).  The output is ``(*B, O)``.

Layout.  Inside, the functions compute with the set and rule axes *first* and the batch axes last (views, no
copies): the sums over rules and over the rules that share a set are then reductions over a leading axis while
the batch, typically the learners, is the contiguous inner one.  Compiled, every loop then runs over the batch
innermost and vectorises (at 1024 learners ~2.3× faster than the same math with the rules innermost); eagerly it
changes nothing but the strides.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor


def gaussian_log_memberships(x: Tensor, centers: Tensor, sigmas: Tensor) -> Tensor:
    """Log-memberships ``-((x - m) / s)²`` of every input in every set, ``(*B, N, M)``, eq. (10).

    The width is ``s = |sigma| + eps`` (``eps`` from ``torch.finfo``): positive whatever an optimizer does to
    ``sigma``, with the paper's gradient (28) for ``sigma > 0``.
    """
    return _sets_last(_antecedent(*_aligned((x, 1), (centers, 2), (sigmas, 2)))[0])


def grid_log_firing(log_memberships: Tensor) -> Tensor:
    """Log firing strengths ``Σ_i log μ_i(x_i)`` of all ``M ** N`` rules of a grid, ``(*B, R)``, eq. (11).

    Rule ``r`` uses set ``r // M**(N-1-i) % M`` on input ``i`` (first input slowest).
    """
    return _grid(log_memberships.movedim(-2, 0).movedim(-1, 1)).movedim(0, -1)


class TSKGradients(NamedTuple):
    """A single-output TSK's output ``(*B,)`` and ``∂y/∂φ`` per batch element, each shaped like its parameter
    broadcast to the batch: centres and widths ``(*B, N, M)``, consequents ``(*B, R, 1)`` (order 0) or
    ``(*B, R, 1, N + 1)`` (order 1)."""

    output: Tensor
    centers: Tensor  # eq. (29), summed over the rules that share each set
    sigmas: Tensor  # eq. (28), summed likewise
    consequents: Tensor  # eq. (25): the normalised firing strengths (times [x, 1] for first order)


def tsk(x: Tensor, centers: Tensor, sigmas: Tensor, consequents: Tensor, order: int = 0) -> Tensor:
    """The crisp output ``(*B, O)`` of a TSK: ``Σ_r w̄_r f_r`` with ``w̄`` of eq. (12), eqs. (13)–(14).

    Differentiable in every argument; the backward pass is the closed form of eqs. (25), (28), (29).
    """
    tensors = (x, centers, sigmas, consequents)
    if torch.is_grad_enabled() and any(t.requires_grad for t in tensors):
        return _TSKFunction.apply(x, centers, sigmas, consequents, order)
    return _forward(x, centers, sigmas, consequents, order)[0]


def tsk_firing(x: Tensor, centers: Tensor, sigmas: Tensor) -> Tensor:
    """The normalised firing strengths ``w̄`` of eq. (12), ``(*B, R)`` (a softmax of eq. (11): no 0/0)."""
    log_mu = _antecedent(*_aligned((x, 1), (centers, 2), (sigmas, 2)))[0]
    return _softmax_over_rules(_grid(log_mu)).movedim(0, -1)


def tsk_output_and_gradients(x: Tensor, centers: Tensor, sigmas: Tensor, consequents: Tensor,
                             order: int = 0) -> TSKGradients:
    """A single-output TSK's output and ``∂y/∂φ`` for every parameter and batch element, eqs. (25), (28), (29).

    ``consequents`` must have ``O = 1``.  With the learners as the batch (``x`` ``(L, N)``, parameters
    ``(L, …)``) this is each learner's gradient, ready for a TD(λ) update.
    """
    if consequents.shape[-1 if order == 0 else -2] != 1:
        raise ValueError(f"tsk_output_and_gradients needs a single-output system, got consequents of shape "
                         f"{tuple(consequents.shape)}")
    y, saved = _forward(x, centers, sigmas, consequents, order)
    grads = _backward(saved, torch.ones_like(y), order)
    return TSKGradients(y.squeeze(-1), grads["centers"], grads["sigmas"], grads["consequents"])


# ---------------------------------------------------------------------------------------------- implementation
# Internal layout: sets/rules first, batch last. ``_sets_first`` turns a (*P, N, M) parameter into (N, M, *P).
def _sets_first(t: Tensor) -> Tensor:
    return t.movedim(-2, 0).movedim(-1, 1)


def _sets_last(t: Tensor) -> Tensor:
    return t.movedim(0, -1).movedim(0, -1)


def _antecedent(x: Tensor, centers: Tensor, sigmas: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """``log μ``, ``z = (x - m) / s``, ``s`` and ``sigma``, all ``(N, M, *B)``."""
    n_inputs = centers.shape[-2]
    if x.shape[-1] != n_inputs or sigmas.shape[-2:] != centers.shape[-2:]:
        raise ValueError(f"inputs (*, {x.shape[-1]}), centres {tuple(centers.shape)} and widths "
                         f"{tuple(sigmas.shape)} do not describe the same N inputs")
    sigmas_f = _sets_first(sigmas)
    widths = sigmas_f.abs() + torch.finfo(sigmas.dtype).eps
    z = (x.movedim(-1, 0).unsqueeze(1) - _sets_first(centers)) / widths  # (x - m) / s
    return -z * z, z, widths, sigmas_f  # log of eq. (10)


def _grid(log_mu: Tensor) -> Tensor:
    """``(N, M, *B)`` log-memberships -> ``(R, *B)`` log firing strengths of the grid, eq. (11)."""
    log_w = log_mu[0]
    for i in range(1, log_mu.shape[0]):
        log_w = (log_w.unsqueeze(1) + log_mu[i].unsqueeze(0)).flatten(0, 1)  # the new input varies fastest
    return log_w


def _softmax_over_rules(log_w: Tensor) -> Tensor:
    """``softmax`` over the rule axis (0) of ``(R, *B)``.

    Eagerly, over a rules-last view: ATen then normalises each batch element's rules as one row, with the same
    vector/scalar split of ``exp`` for every element, so a batch of learners gets bit for bit the numbers of a
    loop of single systems.  Compiled, inductor vectorises over the batch with masked tails: also batch-exact.
    """
    if torch.compiler.is_compiling():
        return torch.softmax(log_w, dim=0)
    return torch.softmax(log_w.movedim(0, -1), dim=-1).movedim(-1, 0)


def _per_set(per_rule: Tensor, n_inputs: int, n_mfs: int) -> Tensor:
    """``(R, *B)`` -> ``(N, M, *B)``: for each set, the sum over the rules that use it (the sets are shared by
    the rules, Fig. 2, so a set's gradient sums over them)."""
    if n_inputs == 1:  # (``sum(dim=[])`` would sum everything)
        return per_rule.unsqueeze(0)
    grid = per_rule.unflatten(0, (n_mfs,) * n_inputs)
    return torch.stack([grid.sum(dim=[j for j in range(n_inputs) if j != i]) for i in range(n_inputs)])


def _aligned(*tensors: tuple[Tensor, int]) -> list[Tensor]:
    """Each ``(tensor, trailing)`` with ones prepended to its batch dims (all but its last ``trailing``) up to the
    largest batch rank, so that the batch axes stay right-aligned once the trailing axes move to the front."""
    rank = max(t.dim() - trailing for t, trailing in tensors)
    return [t.reshape((1,) * (rank - t.dim() + trailing) + tuple(t.shape)) for t, trailing in tensors]


def _forward(x: Tensor, centers: Tensor, sigmas: Tensor, consequents: Tensor, order: int) -> tuple[Tensor, dict]:
    if order not in (0, 1):
        raise ValueError(f"order must be 0 or 1, got {order!r}")
    x, centers, sigmas, consequents = _aligned((x, 1), (centers, 2), (sigmas, 2), (consequents, 2 + order))
    log_mu, z, widths, sigmas_f = _antecedent(x, centers, sigmas)
    firing = _softmax_over_rules(_grid(log_mu))  # eq. (12), (R, *B)
    if order == 0:
        k = consequents.movedim(-2, 0).movedim(-1, 1)  # (R, O, *P)
        rule_out = k
        x1 = None
    else:
        k = consequents.movedim(-3, 0).movedim(-2, 1).movedim(-1, 2)  # (R, O, N + 1, *P)
        x1 = torch.cat([x.movedim(-1, 0), torch.ones_like(x[..., :1]).movedim(-1, 0)])  # (N + 1, *B)
        rule_out = (k * x1).sum(2)  # eq. (13), first order: a_r · x + b_r
    y = (firing.unsqueeze(1) * rule_out).sum(0)  # eq. (14), (O, *B)
    saved = {"z": z, "widths": widths, "sigmas": sigmas_f, "firing": firing, "rule_out": rule_out, "y": y,
             "k": k, "x1": x1}
    return y.movedim(0, -1), saved


def _backward(saved: dict, grad_output: Tensor, order: int) -> dict[str, Tensor]:
    """Closed-form vector–Jacobian products, each ``(*B, …)`` (not yet summed to the parameters' shapes)."""
    z, widths, firing = saved["z"], saved["widths"], saved["firing"]
    g = grad_output.movedim(-1, 0)  # (O, *B)
    n_inputs, n_mfs = z.shape[:2]
    # w̄_l Σ_o g_o (f_lo − y_o): the common factor of eqs. (28)–(29), per rule, then summed per set.
    shared = _per_set(firing * (g * (saved["rule_out"] - saved["y"])).sum(1), n_inputs, n_mfs)
    d_log_mu = shared * 2 * z / widths
    grads = {
        "centers": _sets_last(d_log_mu),  # eq. (29)
        "sigmas": _sets_last(d_log_mu * z * torch.sign(saved["sigmas"])),  # eq. (28)
        "x": -d_log_mu.sum(1).movedim(0, -1),
    }
    weighted = firing.unsqueeze(1) * g  # (R, O, *B): ∂L/∂f_ro = w̄_r g_o
    if order == 0:
        grads["consequents"] = weighted.movedim(0, -1).movedim(0, -1)  # eq. (25)
    else:
        k = saved["k"]
        grads["consequents"] = (weighted.unsqueeze(2) * saved["x1"]).movedim(0, -1).movedim(0, -1).movedim(0, -1)
        grads["x"] = grads["x"] + (weighted.unsqueeze(2) * k[:, :, :-1]).sum((0, 1)).movedim(0, -1)
    return grads


def _sum_to(grad: Tensor, like: Tensor) -> Tensor:
    """Reduce a broadcast gradient to the shape of the argument it belongs to."""
    return grad if grad.shape == like.shape else grad.sum_to_size(like.shape)


class _TSKFunction(torch.autograd.Function):
    """:func:`tsk` with the closed-form backward of eqs. (25), (28), (29) (and ``∂y/∂x``)."""

    @staticmethod
    def forward(x: Tensor, centers: Tensor, sigmas: Tensor, consequents: Tensor, order: int) -> Tensor:
        return _forward(x, centers, sigmas, consequents, order)[0]

    @staticmethod
    def setup_context(ctx, inputs, output) -> None:
        x, centers, sigmas, consequents, order = inputs
        ctx.order = order
        ctx.save_for_backward(x, centers, sigmas, consequents)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad_output: Tensor):
        x, centers, sigmas, consequents = ctx.saved_tensors
        _, saved = _forward(x, centers, sigmas, consequents, ctx.order)
        grads = _backward(saved, grad_output, ctx.order)
        needs = ctx.needs_input_grad
        return (_sum_to(grads["x"], x) if needs[0] else None,
                _sum_to(grads["centers"], centers) if needs[1] else None,
                _sum_to(grads["sigmas"], sigmas) if needs[2] else None,
                _sum_to(grads["consequents"], consequents) if needs[3] else None,
                None)
