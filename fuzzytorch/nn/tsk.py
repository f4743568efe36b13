"""Takagi–Sugeno–Kang fuzzy inference systems, eqs. (8)–(14) of Desouky & Schwartz (2011)."""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from . import functional as F
from ._learners import check_input, check_learners, expand_to_learners, shared_input, view_for_input
from .membership import GaussianMF, default_mf_labels
from .rules import MAX_RULES, GridRuleBase, check_rule_count


class TSK(nn.Module):
    r"""A TSK fuzzy inference system: Gaussian sets, a grid rule base, normalised weighted-average output.

    Zero order (the paper's, eqs. (13)–(14)): :math:`y = \sum_r \bar\omega_r K_r`.
    First order: :math:`y = \sum_r \bar\omega_r (a_r \cdot x + b_r)`, consequents ``(..., in_features + 1)``
    with the bias last.

    The antecedent (:class:`GaussianMF` + :class:`GridRuleBase`) maps inputs to normalised firing strengths;
    the consequent is a linear map on top, as in PyTSK.  With ``learners=L`` the layer holds ``L``
    independent systems, every parameter with a leading dim ``L``; learners never interact, so
    ``y.sum().backward()`` gives each its own gradient.

    Args:
        in_features: number of inputs ``N``.
        out_features: number of outputs.
        n_mfs: Gaussian sets per input ``M``; the rule base has ``R = M ** N`` rules.
        order: 0 (constant consequents) or 1 (linear consequents).
        learners: number of independent systems ``L``, or ``None`` for one system and no leading dim.
        ranges, centers, sigmas: initial sets, see :class:`GaussianMF`.
        center_jitter, generator: a seeded per-learner start, see :class:`GaussianMF` (each learner's centres
            moved apart, e.g. ``center_jitter=0.2, generator=torch.Generator().manual_seed(0)``).
        consequents: initial consequents, shape ``(R, out)`` (order 0) or ``(R, out, N + 1)`` (order 1), with
            or without the leading ``L``; zeros by default.
        input_names, output_names: names used by :meth:`decision_table` and ``print``.
        max_rules: refuse a grid of more than this many rules (default 4096; None: no cap), before anything is
            allocated: ``M ** N`` grows fast (6 inputs × 5 sets: 15,625 rules).

    Shape:
        - Input: ``(*, N)``, or ``(L, *, N)`` with learners; ``(1, *, N)`` or ``(N,)`` gives the same input to every
          learner.
        - Output: ``(*, out_features)``, or ``(L, *, out_features)``.

    Examples::

        >>> flc = TSK(2, 1, n_mfs=3, ranges=[(-1.0, 1.0), (-2.0, 2.0)])
        >>> flc(torch.zeros(4, 2)).shape
        torch.Size([4, 1])
        >>> seeds = TSK(2, 1, n_mfs=3, learners=32)
        >>> seeds(torch.randn(32, 10, 2)).shape
        torch.Size([32, 10, 1])
        >>> seeds(torch.randn(1, 10, 2)).shape  # one batch for all 32
        torch.Size([32, 10, 1])
    """

    def __init__(
        self,
        in_features: int,
        out_features: int = 1,
        n_mfs: int = 3,
        *,
        order: int = 0,
        learners: int | None = None,
        ranges: Sequence[tuple[float, float]] | None = None,
        centers: Tensor | Sequence | None = None,
        sigmas: Tensor | Sequence | None = None,
        consequents: Tensor | Sequence | None = None,
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
        center_jitter: float = 0.0,
        generator: torch.Generator | None = None,
        max_rules: int | None = MAX_RULES,
        device: torch.device | str | None = None,
        dtype: torch.dtype | None = None,
    ) -> None:
        super().__init__()
        if not isinstance(out_features, int) or out_features < 1:
            raise ValueError(f"out_features must be an integer >= 1, got {out_features!r}")
        if order not in (0, 1):
            raise ValueError(f"order must be 0 (zero-order TSK) or 1 (first-order TSK), got {order!r}")
        check_learners(learners)
        if isinstance(in_features, int) and isinstance(n_mfs, int):
            check_rule_count(in_features, n_mfs, max_rules)  # before any set or rule is built
        self.in_features = in_features
        self.out_features = out_features
        self.order = order
        self.learners = learners
        self.antecedent = GaussianMF(
            in_features, n_mfs, learners=learners, ranges=ranges, centers=centers, sigmas=sigmas,
            center_jitter=center_jitter, generator=generator, device=device, dtype=dtype,
        )
        self.rules = GridRuleBase(in_features, n_mfs, max_rules=max_rules).to(device)
        self.input_names = list(input_names) if input_names is not None else [f"x{i + 1}" for i in range(in_features)]
        self.output_names = (
            list(output_names) if output_names is not None else (["y"] if out_features == 1 else
                                                                 [f"y{k + 1}" for k in range(out_features)])
        )
        if len(self.input_names) != in_features:
            raise ValueError(f"input_names must have {in_features} names, got {len(self.input_names)}")
        if len(self.output_names) != out_features:
            raise ValueError(f"output_names must have {out_features} names, got {len(self.output_names)}")

        trailing = (self.rules.n_rules, out_features) + ((in_features + 1,) if order == 1 else ())
        factory = {"device": device, "dtype": dtype or torch.get_default_dtype()}
        init = torch.zeros(trailing, **factory) if consequents is None else torch.as_tensor(
            consequents, dtype=factory["dtype"])
        init = expand_to_learners(init, learners, trailing, "consequents").to(**factory)
        self.register_buffer("_initial_consequents", init, persistent=False)
        self.consequents = nn.Parameter(torch.empty_like(init))
        self.reset_parameters()

    @property
    def n_mfs(self) -> int:
        return self.antecedent.n_mfs

    @property
    def n_rules(self) -> int:
        return self.rules.n_rules

    def reset_parameters(self) -> None:
        """Restore every parameter to its value at construction."""
        self.antecedent.reset_parameters()
        with torch.no_grad():
            self.consequents.copy_(self._initial_consequents)

    PARAMETERS = ("antecedent.centers", "antecedent.sigmas", "consequents")

    def firing_strengths(self, x: Tensor) -> Tensor:
        """Normalised firing strengths ``w_bar`` of eq. (12), shape ``(..., R)``."""
        return self.rules.normalized(self.antecedent(x))  # the antecedent checks and shares x

    def _parameters_for(self, x: Tensor, params: Mapping[str, Tensor] | None) -> tuple[Tensor, Tensor, Tensor]:
        own = {"antecedent.centers": self.antecedent.centers, "antecedent.sigmas": self.antecedent.sigmas,
               "consequents": self.consequents}
        if params is not None:
            own.update({k: v for k, v in params.items() if k in own})
        return tuple(view_for_input(own[name], self.learners, x) for name in self.PARAMETERS)

    def forward(self, x: Tensor, return_firing: bool = False) -> Tensor | tuple[Tensor, Tensor]:
        """The crisp output of eq. (14) (and, on request, the normalised firing strengths)."""
        check_input(x, self.learners, self.in_features, type(self).__name__)
        x = shared_input(x, self.learners)
        centers, sigmas, consequents = self._parameters_for(x, None)
        out = F.tsk(x, centers, sigmas, consequents, self.order)  # eqs. (10)-(14)
        return (out, F.tsk_firing(x, centers, sigmas)) if return_firing else out

    def output(self, x: Tensor, params: Mapping[str, Tensor] | None = None) -> Tensor:
        """The crisp output ``(L, *, out)`` with ``params`` (by name, as :meth:`output_and_gradients` takes them) in
        place of the layer's own: ``forward`` for pure code, without ``torch.func.functional_call``'s swapping."""
        check_input(x, self.learners, self.in_features, type(self).__name__)
        return F.tsk(x, *self._parameters_for(x, params), self.order)

    def output_and_gradients(self, x: Tensor, params: Mapping[str, Tensor] | None = None
                             ) -> tuple[Tensor, dict[str, Tensor]]:
        """The output ``(L, *)`` of a single-output system and the closed-form ``∂y/∂φ`` of every parameter, per
        batch element (eqs. (25), (28), (29); :func:`fuzzytorch.nn.functional.tsk_output_and_gradients`).

        Args:
            x: inputs ``(L, *, N)`` (``(*, N)`` without learners).
            params: parameter values by name (``"antecedent.centers"``, ``"antecedent.sigmas"``,
                ``"consequents"``, as :meth:`named_parameters` and ``torch.func.functional_call`` name them), in
                place of the layer's own; missing names use the layer's.

        Returns:
            ``(y, grads)``: ``grads[name]`` has the parameter's shape with the batch of ``x`` in front; with one
            input per learner (``x`` ``(L, N)``) that is exactly the parameter's shape, each learner's own gradient.
        """
        check_input(x, self.learners, self.in_features, type(self).__name__)
        x = shared_input(x, self.learners)
        if self.out_features != 1:
            raise ValueError(f"output_and_gradients needs out_features=1, this TSK has {self.out_features}")
        out = F.tsk_output_and_gradients(x, *self._parameters_for(x, params), self.order)
        return out.output, dict(zip(self.PARAMETERS, (out.centers, out.sigmas, out.consequents), strict=True))

    def decision_table(self, learner: int | None = None, output: int = 0) -> DecisionTable:
        """The consequents as a labelled table (the paper's Table I layout) and IF–THEN rules.

        Args:
            learner: which system, for a layer with learners (default 0).
            output: which output.
        """
        consequents = self.consequents.detach()
        if self.learners is not None:
            learner = 0 if learner is None else learner
            if not 0 <= learner < self.learners:
                raise ValueError(f"learner must be in [0, {self.learners - 1}], got {learner}")
            consequents = consequents[learner]
        elif learner is not None:
            raise ValueError("learner is only for layers constructed with learners=L")
        if not 0 <= output < self.out_features:
            raise ValueError(f"output must be in [0, {self.out_features - 1}], got {output}")
        values = consequents[:, output].cpu()
        shape = (self.n_mfs,) * self.in_features + ((self.in_features + 1,) if self.order == 1 else ())
        return DecisionTable(
            values=values.reshape(shape),
            input_names=list(self.input_names),
            mf_labels=[default_mf_labels(self.n_mfs)] * self.in_features,
            output_name=self.output_names[output],
            order=self.order,
        )

    def extra_repr(self) -> str:
        learners = f", learners={self.learners}" if self.learners is not None else ""
        return (
            f"in_features={self.in_features}, out_features={self.out_features}, n_mfs={self.n_mfs}, "
            f"rules={self.n_rules}, order={self.order}{learners}, inputs={self.input_names}, "
            f"outputs={self.output_names}"
        )


@dataclass
class DecisionTable:
    """The consequents of a grid TSK as a labelled table.

    ``values`` has shape ``(M,) * N`` for a zero-order system (``values[i, j]`` is the consequent of the rule
    "IF x1 is label i AND x2 is label j"), with a trailing ``N + 1`` (coefficients, bias last) for first order.
    ``str(table)`` prints two-input zero-order tables in the paper's layout (rows: first input, columns:
    second input); other tables print as the rule listing.
    """

    values: Tensor
    input_names: list[str]
    mf_labels: list[list[str]]
    output_name: str
    order: int = 0

    def rules(self, precision: int = 4) -> list[str]:
        """A readable IF–THEN listing, one rule a line, in rule order."""
        lines = []
        grid = self.values.reshape(-1, *((self.values.shape[-1],) if self.order == 1 else ()))
        for rule, combination in enumerate(itertools.product(*self.mf_labels)):
            pairs = zip(self.input_names, combination, strict=True)
            premise = " AND ".join(f"{name} is {label}" for name, label in pairs)
            if self.order == 0:
                consequent = _number(grid[rule].item(), precision)
            else:  # a·x + b, each sign written once: "0.5000*x1 - 0.4697*x2 + 0.1000"
                *slopes, bias = grid[rule].tolist()
                terms = [f"{_number(c, precision)}*{name}" for c, name in zip(slopes, self.input_names, strict=True)]
                terms.append(_number(bias, precision))
                consequent = terms[0] + "".join(f" - {t[1:]}" if t.startswith("-") else f" + {t}" for t in terms[1:])
            lines.append(f"IF {premise} THEN {self.output_name} = {consequent}")
        return lines

    def to_markdown(self, precision: int = 4) -> str:
        """A Markdown table (two-input zero-order) or a Markdown list of the rules."""
        if self.order != 0 or len(self.input_names) != 2:
            return "\n".join(f"- {line}" for line in self.rules(precision))
        rows, cols = self.mf_labels
        header = f"| {self.input_names[0]} \\ {self.input_names[1]} | " + " | ".join(cols) + " |"
        sep = "|---|" + "---|" * len(cols)
        body = [
            f"| {rows[i]} | " + " | ".join(_number(v, precision) for v in self.values[i].tolist()) + " |"
            for i in range(len(rows))
        ]
        return "\n".join([header, sep, *body])

    def __str__(self) -> str:
        if self.order != 0 or len(self.input_names) != 2:
            return "\n".join(self.rules())
        rows, cols = self.mf_labels
        corner = f"{self.input_names[0]} \\ {self.input_names[1]}"
        width = max(len(corner), *(len(r) for r in rows))
        lines = [corner.ljust(width) + "".join(f"{c:>10}" for c in cols)]
        for i, label in enumerate(rows):
            lines.append(label.ljust(width) + "".join(f"{_number(v, 4):>10}" for v in self.values[i].tolist()))
        return "\n".join(lines)


def _number(value: float, precision: int) -> str:
    """``value`` with ``precision`` decimals, never as ``-0.0000``."""
    text = f"{value:.{precision}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text

