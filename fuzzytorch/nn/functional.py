"""The math of the fuzzy layers, written once: eqs. (10)–(14) and their closed-form gradients (25), (28), (29).

Every layer of :mod:`fuzzytorch.nn` runs these functions, the training engine compiles them inside agents, and
``torch.func`` and tests call them directly; nowhere else is a TSK computed.

- :func:`gaussian_log_memberships`: eq. (10) in the log domain; :func:`triangular_log_memberships`,
  :func:`trapezoidal_log_memberships`, :func:`bell_log_memberships`, :func:`sigmoid_log_memberships`,
  :func:`two_sided_gaussian_log_memberships`: the other shapes, each finite for every finite input.
- :func:`grid_log_firing`: the product t-norm of eq. (11) over a grid rule base, as a sum of logs;
  :func:`per_rule_log_firing`: the same over a rule base where each rule has its own set on every input.
- :func:`log_firing`: product, HTSK or LogTSK firing from those sums; :func:`normalized_firing`: the softmax of
  eq. (12), with an optional rule mask; :func:`tsk_from_firing`: eqs. (13)–(14) from normalised firing strengths.
- :func:`tsk`: the crisp output of a zero- or first-order TSK with Gaussian sets on a grid and the product,
  eqs. (10)–(14) (differentiable: its backward is the closed form).
- :func:`tsk_output_and_gradients`: the output and ``∂y/∂φ`` of every parameter in one pass, eqs. (25), (28),
  (29), for learners that update a system every tick.

Closed-form gradients exist for the paper's model (Gaussian sets, a grid with the same ``M`` on every input, the
product): :func:`tsk` and :func:`tsk_output_and_gradients`.  Every other combination is differentiated by autograd
through the functions above.

Inputs.  These functions check shapes, never values (a value check is a host sync that a compiled engine cannot
afford): they expect finite inputs within ``1 / sqrt(eps)`` widths of the sets, where every log-membership is
exact.  :class:`~fuzzytorch.nn.TSK`'s ``forward`` refuses non-finite inputs and saturates huge ones before calling
them.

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

from collections.abc import Sequence
from typing import NamedTuple

import torch
from torch import Tensor


def gaussian_log_memberships(x: Tensor, centers: Tensor, sigmas: Tensor) -> Tensor:
    """Log-memberships ``-((x - m) / s)²`` of every input in every set, ``(*B, N, M)``, eq. (10).

    The width is ``s = |sigma| + eps`` (``eps`` from ``torch.finfo``): positive whatever an optimizer does to
    ``sigma``, with the paper's gradient (28) for ``sigma > 0``.
    """
    z = _standardized(x.unsqueeze(-1), centers, sigmas)[0]
    return -z * z


def triangular_log_memberships(x: Tensor, centers: Tensor, left_widths: Tensor, right_widths: Tensor) -> Tensor:
    """Log-memberships ``(*B, N, M)`` of triangles: 1 at the centre ``c``, 0 at ``c - l`` and ``c + r``.

    ``μ = max(0, min(1 + (x - c) / l, 1 - (x - c) / r))`` with ``l = |left_widths| + eps``, ``r = |right_widths| +
    eps``; its log is :func:`compact_log`'s, finite everywhere (outside the support: a Gaussian tail in the distance).
    """
    u = x.unsqueeze(-1) - centers
    return compact_log(torch.minimum(1 + u / positive(left_widths), 1 - u / positive(right_widths)))


def trapezoidal_log_memberships(x: Tensor, centers: Tensor, plateaus: Tensor, left_widths: Tensor,
                                right_widths: Tensor) -> Tensor:
    """Log-memberships ``(*B, N, M)`` of trapezoids: 1 on ``[c - p, c + p]`` (``p = |plateaus|``), falling linearly
    to 0 over ``l = |left_widths| + eps`` on the left and ``r = |right_widths| + eps`` on the right.

    ``μ = max(0, min(1, 1 + (x - c + p) / l, 1 - (x - c - p) / r))``, its log as :func:`compact_log`'s.
    """
    u, p = x.unsqueeze(-1) - centers, plateaus.abs()
    ramps = torch.minimum(1 + (u + p) / positive(left_widths), 1 - (u - p) / positive(right_widths))
    return compact_log(ramps.clamp(max=1.0))


def bell_log_memberships(x: Tensor, centers: Tensor, sigmas: Tensor, slopes: Tensor) -> Tensor:
    """Log-memberships ``(*B, N, M)`` of generalised bells ``μ = 1 / (1 + |(x - c) / a|^(2b))``.

    ``a = |sigmas| + eps`` (``μ = 1/2`` at ``|x - c| = a``), ``b = |slopes| + eps``.  Computed as
    ``-softplus(2b log(|z| + tiny))``: no overflow of ``|z|^(2b)`` far out, and a finite gradient at the centre.
    """
    z = (x.unsqueeze(-1) - centers) / positive(sigmas)
    return -torch.nn.functional.softplus(2 * positive(slopes) * torch.log(z.abs() + torch.finfo(z.dtype).tiny))


def sigmoid_log_memberships(x: Tensor, centers: Tensor, slopes: Tensor) -> Tensor:
    """Log-memberships ``(*B, N, M)`` of sigmoids ``μ = 1 / (1 + exp(-a (x - c)))`` (``a = slopes``: its sign is the
    direction, ``a > 0`` rising), as ``logsigmoid``: finite for every finite input."""
    return torch.nn.functional.logsigmoid(slopes * (x.unsqueeze(-1) - centers))


def two_sided_gaussian_log_memberships(x: Tensor, centers: Tensor, plateaus: Tensor, left_widths: Tensor,
                                       right_widths: Tensor) -> Tensor:
    """Log-memberships ``(*B, N, M)`` of two-sided Gaussians: 1 on ``[c - p, c + p]`` (``p = |plateaus|``), a
    Gaussian shoulder of width ``l = |left_widths| + eps`` below and ``r = |right_widths| + eps`` above:
    ``log μ = -(relu(c - p - x) / l)² - (relu(x - c - p) / r)²``."""
    u, p = x.unsqueeze(-1) - centers, plateaus.abs()
    below, above = torch.relu(-u - p) / positive(left_widths), torch.relu(u - p) / positive(right_widths)
    return -below * below - above * above


def positive(width: Tensor) -> Tensor:
    """``|width| + eps`` (``eps`` from ``torch.finfo``): a length that stays positive whatever an optimizer does,
    with the gradient of ``width`` itself where it is positive (the Gaussian widths' rule, eq. (28))."""
    return width.abs() + torch.finfo(width.dtype).eps


def compact_log(t: Tensor) -> Tensor:
    """``log max(t, tiny) - min(t, 0)²``: the log-membership of a set whose membership is ``max(t, 0)``.

    Inside the support (``t >= tiny``) it is ``log t`` exactly.  Outside (``t < 0``) the membership is 0 and its
    log ``-inf``: a point that no rule covers would give a softmax of all ``-inf`` (0/0).  There the function
    continues as ``log(tiny) - t²``, ``-t`` being the distance to the support in units of the set's slope width: a
    Gaussian tail beyond the support, finite, continuous, decreasing away from the set, so that far from every set
    the nearest one dominates, as it does with Gaussian sets.  (``tiny``: ``torch.finfo(dtype).tiny``.)
    """
    outside = t.clamp(max=0.0)
    return torch.log(t.clamp(min=torch.finfo(t.dtype).tiny)) - outside * outside


def grid_log_firing(log_memberships: Tensor, n_mfs: Sequence[int] | None = None) -> Tensor:
    """Log firing strengths ``Σ_i log μ_i(x_i)`` of all rules of a grid, ``(*B, R)``, eq. (11).

    With ``M`` sets on every input (``n_mfs=None``, log-memberships ``(*B, N, M)``), ``R = M ** N`` and rule ``r``
    uses set ``r // M**(N-1-i) % M`` on input ``i`` (first input slowest).  With ``n_mfs = (M_1, …, M_N)``, input
    ``i`` uses its first ``M_i`` of the ``max(n_mfs)`` sets given, ``R = Π M_i``, in the same order.
    """
    return _grid(log_memberships.movedim(-2, 0).movedim(-1, 1), n_mfs).movedim(0, -1)


def per_rule_log_firing(log_memberships: Tensor) -> Tensor:
    """Log firing strengths ``Σ_i log μ_{i,r}(x_i)`` of a rule base where rule ``r`` has its own set ``r`` on every
    input: log-memberships ``(*B, N, R)`` -> ``(*B, R)``, memory and time linear in ``N × R``."""
    return log_memberships.sum(-2)


FIRINGS = ("product", "htsk", "logtsk")


def log_firing(log_products: Tensor, n_inputs: int, firing: str = "product") -> Tensor:
    r"""The unnormalised log firing strengths ``(*B, R)`` whose softmax over the rules is ``w̄``.

    From ``s_r = Σ_i log μ_{i,r}(x_i)`` (the product t-norm in the log domain, ``log_products``):

    - ``"product"``: ``s_r`` (eq. (11); normalised, eq. (12)).
    - ``"htsk"``: ``s_r / N``, the log of the geometric mean of the memberships (Cui, Wu & Xu 2021, "Curse of
      dimensionality for TSK fuzzy neural networks"): the softmax no longer saturates as ``N`` grows.
    - ``"logtsk"``: ``-log(-s_r)``, so that ``w̄_r = (1 / -s_r) / Σ_k (1 / -s_k)`` (the same paper's LogTSK, the
      inverse-log normalisation of highFIS's ``InvLogDefuzzifier``); ``-s_r`` is floored at ``tiny``, so a point
      at every centre of a rule gives that rule a large but finite score.
    """
    if firing == "product":
        return log_products
    if firing == "htsk":
        return log_products / n_inputs
    if firing == "logtsk":
        return -torch.log((-log_products).clamp(min=torch.finfo(log_products.dtype).tiny))
    raise ValueError(f"firing must be one of {FIRINGS}, got {firing!r}")


def normalized_firing(log_firing: Tensor, rule_mask: Tensor | None = None) -> Tensor:
    """``w̄ = softmax(log_firing)`` over the rules (the last axis), eq. (12) without 0/0.

    ``rule_mask`` (bool, or float ``>= 0``, broadcastable to ``log_firing``) weights each rule's firing before the
    normalisation: a rule with mask 0 gets ``w̄ = 0`` (DropRule).  A sample whose rules are all masked keeps every
    rule (its mask is ignored): there is no output without a rule, and a silent 0 would be wrong.
    """
    if rule_mask is None:
        return torch.softmax(log_firing, dim=-1)
    mask = rule_mask.to(log_firing.dtype).expand_as(log_firing)
    log_mask = torch.log(mask)  # 0 -> -inf: the rule's weight is 0
    return torch.softmax(torch.where((mask > 0).any(-1, keepdim=True), log_firing + log_mask, log_firing), dim=-1)


def tsk_from_firing(firing: Tensor, x: Tensor, consequents: Tensor, order: int = 0) -> Tensor:
    """The crisp output ``(*B, O)`` of eqs. (13)–(14) from normalised firing strengths ``(*B, R)`` (any rule base,
    firing and shape), the input ``(*B, N)`` and consequents ``(*P, R, O)`` or ``(*P, R, O, N + 1)``."""
    _check_order(order)
    x, firing, consequents = _aligned((x, 1), (firing, 1), (consequents, 2 + order))
    return _defuzzify(firing.movedim(-1, 0), x, consequents, order)[0].movedim(0, -1)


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
                             order: int = 0, n_mfs: Sequence[int] | None = None) -> TSKGradients:
    """A single-output TSK's output and ``∂y/∂φ`` for every parameter and batch element, eqs. (25), (28), (29).

    ``consequents`` must have ``O = 1``.  With the learners as the batch (``x`` ``(L, N)``, parameters
    ``(L, …)``) this is each learner's gradient, ready for a TD(λ) update.  With ``n_mfs`` (one count per input,
    :func:`grid_log_firing`'s layout) input ``i`` uses its first ``n_mfs[i]`` sets of the ``(…, N, max)``
    parameters; the sets it does not use get a zero gradient.
    """
    if consequents.shape[-1 if order == 0 else -2] != 1:
        raise ValueError(f"tsk_output_and_gradients needs a single-output system, got consequents of shape "
                         f"{tuple(consequents.shape)}")
    y, saved = _forward(x, centers, sigmas, consequents, order, n_mfs)
    grads = _backward(saved, torch.ones_like(y), order, n_mfs)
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
    z, widths = _standardized(x.movedim(-1, 0).unsqueeze(1), _sets_first(centers), sigmas_f)
    return -z * z, z, widths, sigmas_f  # log of eq. (10)


def _standardized(x: Tensor, centers: Tensor, sigmas: Tensor) -> tuple[Tensor, Tensor]:
    """``z = (x - m) / s`` and ``s = |sigma| + eps`` of broadcastable tensors: the Gaussian of eq. (10)."""
    widths = positive(sigmas)
    return (x - centers) / widths, widths


def _grid(log_mu: Tensor, n_mfs: Sequence[int] | None = None) -> Tensor:
    """``(N, M, *B)`` log-memberships -> ``(R, *B)`` log firing strengths of the grid, eq. (11) (input ``i`` with
    its first ``n_mfs[i]`` sets when given)."""
    def sets(i: int) -> Tensor:
        return log_mu[i] if n_mfs is None else log_mu[i, :n_mfs[i]]

    log_w = sets(0)
    for i in range(1, log_mu.shape[0]):
        log_w = (log_w.unsqueeze(1) + sets(i).unsqueeze(0)).flatten(0, 1)  # the new input varies fastest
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


def _per_set(per_rule: Tensor, n_inputs: int, n_mfs: int, counts: Sequence[int] | None = None) -> Tensor:
    """``(R, *B)`` -> ``(N, M, *B)``: for each set, the sum over the rules that use it (the sets are shared by
    the rules, Fig. 2, so a set's gradient sums over them); with ``counts`` (sets per input, ``M`` their largest)
    the sets an input does not use get 0."""
    if n_inputs == 1:  # (``sum(dim=[])`` would sum everything)
        return per_rule.unsqueeze(0) if counts is None else _padded(per_rule, n_mfs)
    grid = per_rule.unflatten(0, (n_mfs,) * n_inputs if counts is None else tuple(counts))
    sums = [grid.sum(dim=[j for j in range(n_inputs) if j != i]) for i in range(n_inputs)]
    return torch.stack(sums if counts is None else [_padded(t, n_mfs) for t in sums])


def _padded(per_set: Tensor, size: int) -> Tensor:
    """``(m, *B)`` -> ``(size, *B)`` with zeros for the sets beyond ``m``."""
    return torch.cat([per_set, per_set.new_zeros((size - per_set.shape[0], *per_set.shape[1:]))])


def _aligned(*tensors: tuple[Tensor, int]) -> list[Tensor]:
    """Each ``(tensor, trailing)`` with ones prepended to its batch dims (all but its last ``trailing``) up to the
    largest batch rank, so that the batch axes stay right-aligned once the trailing axes move to the front."""
    rank = max(t.dim() - trailing for t, trailing in tensors)
    return [t.reshape((1,) * (rank - t.dim() + trailing) + tuple(t.shape)) for t, trailing in tensors]


def _forward(x: Tensor, centers: Tensor, sigmas: Tensor, consequents: Tensor, order: int,
             n_mfs: Sequence[int] | None = None) -> tuple[Tensor, dict]:
    _check_order(order)
    x, centers, sigmas, consequents = _aligned((x, 1), (centers, 2), (sigmas, 2), (consequents, 2 + order))
    log_mu, z, widths, sigmas_f = _antecedent(x, centers, sigmas)
    firing = _softmax_over_rules(_grid(log_mu, n_mfs))  # eq. (12), (R, *B)
    y, rule_out, k, x1 = _defuzzify(firing, x, consequents, order)
    saved = {"z": z, "widths": widths, "sigmas": sigmas_f, "firing": firing, "rule_out": rule_out, "y": y,
             "k": k, "x1": x1}
    return y.movedim(0, -1), saved


def _check_order(order: int) -> None:
    if order not in (0, 1):
        raise ValueError(f"order must be 0 or 1, got {order!r}")


def _defuzzify(firing: Tensor, x: Tensor, consequents: Tensor, order: int
               ) -> tuple[Tensor, Tensor, Tensor, Tensor | None]:
    """Eqs. (13)–(14): ``y`` ``(O, *B)`` from the normalised firing ``(R, *B)``, the (aligned) input ``(*B, N)`` and
    consequents ``(*P, R, O[, N + 1])``; also each rule's output, the consequents and ``[x, 1]`` in the rules-first
    layout, for the closed-form backward."""
    if order == 0:
        k = consequents.movedim(-2, 0).movedim(-1, 1)  # (R, O, *P)
        rule_out = k
        x1 = None
    else:
        k = consequents.movedim(-3, 0).movedim(-2, 1).movedim(-1, 2)  # (R, O, N + 1, *P)
        x1 = torch.cat([x.movedim(-1, 0), torch.ones_like(x[..., :1]).movedim(-1, 0)])  # (N + 1, *B)
        rule_out = (k * x1).sum(2)  # eq. (13), first order: a_r · x + b_r
    y = (firing.unsqueeze(1) * rule_out).sum(0)  # eq. (14), (O, *B)
    return y, rule_out, k, x1


def _backward(saved: dict, grad_output: Tensor, order: int, counts: Sequence[int] | None = None
              ) -> dict[str, Tensor]:
    """Closed-form vector–Jacobian products, each ``(*B, …)`` (not yet summed to the parameters' shapes)."""
    z, widths, firing = saved["z"], saved["widths"], saved["firing"]
    g = grad_output.movedim(-1, 0)  # (O, *B)
    n_inputs, n_mfs = z.shape[:2]
    # w̄_l Σ_o g_o (f_lo − y_o): the common factor of eqs. (28)–(29), per rule, then summed per set.
    shared = _per_set(firing * (g * (saved["rule_out"] - saved["y"])).sum(1), n_inputs, n_mfs, counts)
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
