"""Helpers for the leading learner dimension shared by every fuzzy layer."""

from __future__ import annotations

import torch
from torch import Tensor


def check_learners(learners: int | None) -> None:
    """Validate the ``learners`` constructor argument."""
    if learners is not None and (not isinstance(learners, int) or isinstance(learners, bool) or learners < 1):
        raise ValueError(f"learners must be None or an integer >= 1, got {learners!r}")


def expand_to_learners(value: Tensor, learners: int | None, trailing_shape: tuple[int, ...], name: str) -> Tensor:
    """Broadcast an initial value of shape ``trailing_shape`` or ``(L, *trailing_shape)`` to the layer's shape."""
    value = torch.as_tensor(value, dtype=torch.get_default_dtype()) if not torch.is_tensor(value) else value
    target = trailing_shape if learners is None else (learners, *trailing_shape)
    if tuple(value.shape) == trailing_shape:
        return value.expand(target).clone()
    if learners is not None and tuple(value.shape) == target:
        return value.clone()
    allowed = f"{trailing_shape}" if learners is None else f"{trailing_shape} or {target}"
    raise ValueError(f"{name} must have shape {allowed}, got {tuple(value.shape)}")


def shared_input(x: Tensor, learners: int | None) -> Tensor:
    """``x`` with a learner dim: an input ``(N,)`` of a layer with learners becomes ``(1, N)``, one input for every
    learner (``(1, *, N)`` broadcasts as it is); anything else is returned unchanged."""
    return x.unsqueeze(0) if learners is not None and x.dim() == 1 else x


def view_for_input(param: Tensor, learners: int | None, x: Tensor) -> Tensor:
    """Reshape ``param`` of shape ``(L, *P)`` to ``(L, 1, ..., 1, *P)`` so it broadcasts over ``x``'s batch dims.

    ``x`` has shape ``(L, *, N)`` or ``(1, *, N)``: one singleton dim is inserted for each dim of ``*``.  Without
    learners, plain broadcasting does and ``param`` is returned as is.
    """
    if learners is None:
        return param
    return param.view(param.shape[0], *([1] * (x.dim() - 2)), *param.shape[1:])


def check_input(x: Tensor, learners: int | None, in_features: int, layer: str) -> None:
    """Raise a clear ``ValueError`` when ``x`` is not ``(L, *, in_features)``, ``(1, *, in_features)`` or
    ``(in_features,)`` (with learners) or ``(*, in_features)`` (without)."""
    if x.dim() == 0 or x.shape[-1] != in_features:
        raise ValueError(
            f"{layer} expects inputs whose last dimension is in_features={in_features}, got shape {tuple(x.shape)}"
        )
    if learners is not None and x.dim() > 1 and x.shape[0] not in (1, learners):
        raise ValueError(
            f"{layer} holds learners={learners} systems and expects inputs of shape (learners, *, {in_features}), "
            f"or (1, *, {in_features}) for inputs shared by every learner (x.unsqueeze(0)), got {tuple(x.shape)}"
        )


def check_input_values(x: Tensor, layer: str, dtype: torch.dtype) -> Tensor:
    """``x`` checked for an eager layer entry point: bool and complex inputs are refused, integers cast to the
    layer's ``dtype``, and non-finite values (nan, ±inf) refused with a ``ValueError``.

    The finiteness check reads a value back to the host, so it is skipped while ``torch.compile`` traces; the
    functional core (:mod:`fuzzytorch.nn.functional`) never checks values and expects finite inputs.
    """
    if x.dtype == torch.bool or x.is_complex():
        raise ValueError(f"{layer} takes real-valued inputs, got a {x.dtype} tensor; cast it, e.g. x.to({dtype})")
    if not x.is_floating_point():
        x = x.to(dtype)
    if not torch.compiler.is_compiling() and not bool(torch.isfinite(x).all()):
        bad = x[~torch.isfinite(x)].unique().tolist()
        raise ValueError(f"{layer} inputs x must be finite, got {bad} (at {int((~torch.isfinite(x)).sum())} "
                         f"positions); a missing value has no membership: impute or drop it first")
    return x
