"""TD(λ) with an eligibility trace per parameter, eqs. (6), (7), (30) and (31) of Desouky & Schwartz (2011).

:func:`td_lambda` is the update, written once and pure (new tensors out, nothing changed in place), so that it
runs inside compiled training ticks; :class:`TDLambda` is the ``torch.optim`` shell around it for imperative loops
(``backward()`` then ``step(td_error)``), as ``torch.optim.SGD.step`` calls ``sgd()``.  :class:`Traces` holds a
module's traces as buffers, for agents that carry them in their own state.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import torch
from torch import Tensor, nn
from torch.optim import Optimizer


def _validate(lr: float | Tensor, gamma: float, lam: float) -> None:
    lr_ok = bool((torch.as_tensor(lr) >= 0).all()) if torch.is_tensor(lr) else lr >= 0
    if not lr_ok:
        raise ValueError(f"Invalid lr: {lr} (must be >= 0)")
    if not 0.0 < gamma <= 1.0:
        raise ValueError(f"Invalid gamma: {gamma} (must be in (0, 1])")
    if not 0.0 <= lam <= 1.0:
        raise ValueError(f"Invalid lam: {lam} (must be in [0, 1])")


def _per_learner(value: Tensor, param: Tensor, name: str) -> Tensor:
    """View a scalar or a ``(L,)`` tensor so that it broadcasts over ``param``'s leading learner dim."""
    if value.dim() == 0:
        return value
    if value.dim() == 1 and param.dim() >= 1 and param.shape[0] == value.shape[0]:
        return value.view(-1, *([1] * (param.dim() - 1)))
    raise ValueError(
        f"{name} must be a scalar or have shape (L,) matching the learner dim of every parameter; got "
        f"{tuple(value.shape)} for a parameter of shape {tuple(param.shape)}"
    )


def td_lambda(params: Mapping[str, Tensor], grads: Mapping[str, Tensor], td_error: float | Tensor,
              lr: float | Tensor, decay: float, traces: Mapping[str, Tensor] | None = None,
              active: Tensor | None = None) -> tuple[dict[str, Tensor], dict[str, Tensor] | None]:
    r"""One TD(λ) step for every parameter that has a gradient, as new tensors.

    .. math::
        e \leftarrow \text{decay} \cdot e + g \quad \text{eq. (6)}, \qquad
        \phi \leftarrow \phi + \text{lr} \cdot \text{td\_error} \cdot e \quad \text{eqs. (7), (30), (31)}

    Args:
        params: parameters by name, each ``(L, …)`` (or without a learner dim when ``td_error``, ``lr`` and
            ``active`` are scalars).
        grads: ``∂f/∂φ`` by name, for the parameters that learn (a subset of ``params``, same shapes).
        td_error: the TD error (or the actor's signal), a scalar or ``(L,)``.
        lr: learning rate ``≥ 0``, a scalar or ``(L,)``.
        decay: ``γλ``.
        traces: the eligibility traces by name, for every name in ``grads``; ``None`` is λ = 0 (the trace is the
            gradient itself, eq. (31)) and keeps no trace.
        active: bool ``(L,)``: only these learners move (the others keep parameters and traces).

    Returns:
        ``(params, traces)``: dicts with every name of the inputs, the untouched ones passed through.
    """
    new_params, new_traces = dict(params), (dict(traces) if traces is not None else None)
    for name, grad in grads.items():
        p = params[name]
        trace = grad if traces is None else traces[name] * decay + grad  # eq. (6)
        rate = _per_learner(torch.as_tensor(lr, dtype=p.dtype, device=p.device), p, "lr")
        update = rate * _per_learner(torch.as_tensor(td_error, dtype=p.dtype, device=p.device), p, "td_error") * trace
        # eqs. (7), (30), (31)
        if active is None:
            new_params[name] = p + update
        else:
            keep = _per_learner(active, p, "active")
            new_params[name] = torch.where(keep, p + update, p)
        if new_traces is not None:
            new_traces[name] = trace if active is None else torch.where(keep, trace, traces[name])
    return new_params, new_traces


class Traces(nn.Module):
    """Eligibility traces as buffers named like the parameters they follow (``Traces(critic.named_parameters())``
    has a buffer ``antecedent.centers`` for the parameter ``antecedent.centers``), all zeros at first."""

    def __init__(self, named_parameters: Iterable[tuple[str, Tensor]]) -> None:
        super().__init__()
        for name, p in named_parameters:
            *path, leaf = name.split(".")
            module: nn.Module = self
            for part in path:
                if not hasattr(module, part):
                    module.add_module(part, nn.Module())
                module = getattr(module, part)
            module.register_buffer(leaf, torch.zeros_like(p, memory_format=torch.contiguous_format).detach())


class TDLambda(Optimizer):
    r"""Gradient-ascent TD(λ): an eligibility trace per parameter, scaled by a TD error.

    After the user's ``f.backward()`` of the approximated function ``f`` (``Q(s_t, a_t)`` for a critic, ``u`` for
    an actor), :meth:`step` applies, for every parameter ``φ`` with gradient ``g = ∂f/∂φ``:

    .. math::
        e \leftarrow \gamma \lambda e + g \quad \text{eq. (6)}, \qquad
        \phi \leftarrow \phi + \text{lr} \cdot \text{td\_error} \cdot e \quad \text{eqs. (7), (30)}

    With ``lam=0`` the trace is the gradient itself and the update is the plain one of eq. (31),
    ``φ ← φ + lr · signal · ∂u/∂φ`` (pass the actor's signal ``Δ (u_c − u) / σ_n`` as ``td_error``).

    Learners: ``td_error`` (and ``lr``) may be a scalar or one value per learner, shape ``(L,)``, broadcast over
    the leading learner dim of every parameter.  ``active`` (bool ``(L,)``) restricts a step to some learners:
    the others keep their traces and parameters untouched (frozen or finished learners).

    Args:
        params: parameters or parameter groups.
        lr: learning rate ``≥ 0``, a float or a ``(L,)`` tensor; change it between steps through
            ``param_groups[k]["lr"]`` (the schedules of eqs. (38)–(39)).
        gamma: discount factor in ``(0, 1]``.
        lam: trace-decay parameter λ in ``[0, 1]``.

    Examples::

        >>> critic = torch.nn.Linear(3, 1)
        >>> opt = TDLambda(critic.parameters(), lr=0.1, gamma=0.95, lam=0.9)
        >>> q = critic(torch.ones(3)).sum()
        >>> opt.zero_grad(); q.backward(); opt.step(td_error=0.5)
    """

    def __init__(
        self, params: Iterable, lr: float | Tensor = 1e-2, gamma: float = 1.0, lam: float = 0.0
    ) -> None:
        _validate(lr, gamma, lam)
        super().__init__(params, {"lr": lr, "gamma": gamma, "lam": lam})

    def add_param_group(self, param_group: dict) -> None:
        super().add_param_group(param_group)
        group = self.param_groups[-1]
        _validate(group["lr"], group["gamma"], group["lam"])

    def eligibility(self, param: Tensor) -> Tensor:
        """The eligibility trace of ``param`` (zeros before the first step)."""
        state = self.state[param]
        if "eligibility" not in state:
            state["eligibility"] = torch.zeros_like(param, memory_format=torch.preserve_format)
        return state["eligibility"]

    @torch.no_grad()
    def step(self, td_error: float | Tensor, active: Tensor | None = None) -> None:  # type: ignore[override]
        """Decay the traces, add ``p.grad`` to them, and move each parameter by ``lr · td_error · trace``."""
        for group in self.param_groups:
            params = {i: p for i, p in enumerate(group["params"]) if p.grad is not None}
            if not params:
                continue
            like = next(iter(params.values()))
            td = torch.as_tensor(td_error, dtype=like.dtype, device=like.device)
            new_params, new_traces = td_lambda(
                params, {i: p.grad for i, p in params.items()}, td, group["lr"], group["gamma"] * group["lam"],
                traces={i: self.eligibility(p) for i, p in params.items()}, active=active)
            for i, p in params.items():
                self.eligibility(p).copy_(new_traces[i])
                p.copy_(new_params[i])

    @torch.no_grad()
    def reset_traces(self, mask: Tensor | None = None) -> None:
        """Zero every trace (``mask=None``), or only those of the learners where ``mask`` (bool ``(L,)``) is True."""
        for group in self.param_groups:
            for p in group["params"]:
                state = self.state[p]
                if "eligibility" not in state:
                    continue
                if mask is None:
                    state["eligibility"].zero_()
                else:
                    state["eligibility"].masked_fill_(_per_learner(mask, p, "mask"), 0.0)
