"""Takagi–Sugeno–Kang fuzzy inference systems, eqs. (8)–(14) of Desouky & Schwartz (2011), and beyond the paper:
other membership shapes, a per-rule rule base, HTSK and LogTSK firing."""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from . import functional as F
from ._learners import check_input, check_input_values, check_learners, expand_to_learners, shared_input, view_for_input
from .membership import SHAPES, GaussianMF, MembershipFunctions, default_mf_labels
from .rules import MAX_RULES, GridRuleBase, PerRuleBase, check_rule_count

RULE_BASES = ("grid", "per_rule")


class TSK(nn.Module):
    r"""A TSK fuzzy inference system: fuzzy sets, a rule base, a firing, a normalised weighted-average output.

    Zero order (the paper's, eqs. (13)–(14)): :math:`y = \sum_r \bar\omega_r K_r`.
    First order: :math:`y = \sum_r \bar\omega_r (a_r \cdot x + b_r)`, consequents ``(..., in_features + 1)``
    with the bias last.

    The antecedent (sets + rule base + firing) maps inputs to normalised firing strengths; the consequent is a
    linear map on top, as in PyTSK.  The defaults are the paper's model: Gaussian sets on a grid, the product.

    - ``rules="grid"``: every combination of one set per input, ``R = Π n_mfs`` (:class:`GridRuleBase`);
      ``rules="per_rule"``: ``n_rules`` rules, each with its own set on every input, ``R`` free of ``N``, memory
      and time linear in ``R × N`` (:class:`PerRuleBase`; set ``r`` of every input is rule ``r``'s, so
      ``antecedent.centers`` is ``(N, R)``: k-means centres ``(R, N)`` go in transposed).
    - ``firing``: ``"product"`` (eq. (11)), ``"htsk"`` (the geometric mean of the memberships, for many inputs),
      ``"logtsk"`` (inverse-log normalisation), see :func:`fuzzytorch.nn.functional.log_firing`.  Always a softmax
      over log-domain scores: no 0/0.
    - ``membership``: a name of :data:`~fuzzytorch.nn.membership.SHAPES`.

    Closed-form gradients (eqs. (25), (28), (29)) serve the paper's model (Gaussian sets, a grid with the same
    ``n_mfs`` on every input, the product): ``forward``'s backward and :meth:`output_and_gradients`.  Every other
    combination is differentiated by autograd.

    With ``learners=L`` the layer holds ``L`` independent systems, every parameter with a leading dim ``L``;
    learners never interact, so ``y.sum().backward()`` gives each its own gradient.

    Inputs.  ``forward``, :meth:`firing_strengths` and :meth:`log_firing` refuse non-finite and bool inputs with a
    ``ValueError`` (integers are cast to the layer's dtype), and clamp each input to
    ``[min centre - K·extent, max centre + K·extent]`` with ``K = 1 / sqrt(eps)`` (float32: ~2,900 set widths
    beyond the outermost centre), where every log-membership is still exact: a huge finite input gives the output
    at that edge, the dominant (nearest) rule's, and no gradient to the input.  Inside that box nothing changes.
    The value check is skipped while ``torch.compile`` traces (it would be a host sync); :meth:`output` and
    :meth:`output_and_gradients`, the pure paths agents compile, check shapes only and expect finite inputs.

    Args:
        in_features: number of inputs ``N``.
        out_features: number of outputs.
        n_mfs: sets per input for a grid: an integer ``M`` (``R = M ** N``) or one per input (``(3, 5)``: 15
            rules).  Unused by ``rules="per_rule"``.
        rules: ``"grid"`` (default) or ``"per_rule"``.
        n_rules: the rule count of ``rules="per_rule"``.
        firing: ``"product"`` (default), ``"htsk"`` or ``"logtsk"``.
        membership: ``"gaussian"`` (default), ``"triangular"``, ``"trapezoidal"``, ``"bell"``, ``"sigmoid"`` or
            ``"two_sided_gaussian"``.
        order: 0 (constant consequents) or 1 (linear consequents).
        learners: number of independent systems ``L``, or ``None`` for one system and no leading dim.
        ranges: ``[(low, high)] * N`` (finite, ``low < high``): the sets spread evenly over each range, neighbours
            crossing at membership 1/2 (a per-rule base puts rule ``r`` at the ``r``-th of ``R`` points on every
            input); default ``(-1, 1)``.
        centers, sigmas: initial centres and (Gaussian, bell) widths ``(N, S)`` or ``(L, N, S)``, ``S = M``
            (grid) or ``R`` (per rule); see :class:`GaussianMF`.
        mf_params: initial values of the shape's other parameters by name (e.g. ``{"left_widths": …}`` for
            triangles), shaped like ``centers``.
        center_jitter, generator: a seeded per-learner start, see :class:`GaussianMF` (each learner's centres
            moved apart, e.g. ``center_jitter=0.2, generator=torch.Generator().manual_seed(0)``).
        consequents: initial consequents, shape ``(R, out)`` (order 0) or ``(R, out, N + 1)`` (order 1), with
            or without the leading ``L``; zeros by default.
        input_names, output_names: names used by :meth:`decision_table`, :meth:`rules_text` and ``print``.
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
        >>> wide = TSK(100, 2, rules="per_rule", n_rules=64, firing="htsk", order=1)
        >>> wide(torch.randn(256, 100)).shape, wide.antecedent.centers.shape
        (torch.Size([256, 2]), torch.Size([100, 64]))
        >>> TSK(2, 1, n_mfs=(3, 5), membership="triangular").n_rules
        15
    """

    PARAMETERS = ("antecedent.centers", "antecedent.sigmas", "consequents")

    def __init__(
        self,
        in_features: int,
        out_features: int = 1,
        n_mfs: int | Sequence[int] = 3,
        *,
        rules: str = "grid",
        n_rules: int | None = None,
        firing: str = "product",
        membership: str = "gaussian",
        order: int = 0,
        learners: int | None = None,
        ranges: Sequence[tuple[float, float]] | None = None,
        centers: Tensor | Sequence | None = None,
        sigmas: Tensor | Sequence | None = None,
        mf_params: Mapping[str, Tensor | Sequence] | None = None,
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
        if rules not in RULE_BASES:
            raise ValueError(f"rules must be one of {RULE_BASES}, got {rules!r}")
        if firing not in F.FIRINGS:
            raise ValueError(f"firing must be one of {F.FIRINGS}, got {firing!r}")
        if membership not in SHAPES:
            raise ValueError(f"membership must be one of {tuple(SHAPES)}, got {membership!r}")
        check_learners(learners)
        if rules == "grid" and n_rules is not None:
            raise ValueError(f"n_rules is for rules='per_rule' (a grid has prod(n_mfs) rules), got n_rules={n_rules!r}")
        if rules == "grid" and isinstance(in_features, int):
            check_rule_count(in_features, n_mfs, max_rules)  # before any set or rule is built
        rule_base = GridRuleBase(in_features, n_mfs, max_rules=max_rules) if rules == "grid" else \
            PerRuleBase(in_features, n_rules)
        sets_per_input = rule_base.n_mfs if rules == "grid" else rule_base.n_rules
        self.in_features = in_features
        self.out_features = out_features
        self.order = order
        self.learners = learners
        self.rule_base = rules
        self.firing = firing
        given = dict(mf_params or {})
        for name, value in (("centers", centers), ("sigmas", sigmas)):
            if value is not None:
                if name not in SHAPES[membership].parameters:
                    raise ValueError(f"membership={membership!r} has no {name}; pass its parameters "
                                     f"{SHAPES[membership].parameters} by name in mf_params")
                given[name] = value
        common = {"learners": learners, "ranges": ranges, "center_jitter": center_jitter, "generator": generator,
                  "device": device, "dtype": dtype}
        if membership == "gaussian" and set(given) <= {"centers", "sigmas"}:
            self.antecedent = GaussianMF(in_features, sets_per_input, centers=given.get("centers"),
                                         sigmas=given.get("sigmas"), **common)
        else:
            self.antecedent = MembershipFunctions(in_features, sets_per_input, membership, params=given, **common)
        self.rules = rule_base.to(device)
        # The paper's model: the closed-form gradients of eqs. (25), (28), (29) apply.
        self._closed_form = rules == "grid" and rule_base.uniform and membership == "gaussian" and firing == "product"
        # ... and their per-set gradients with counts that differ per input (output_and_gradients)
        self._closed_gradients = rules == "grid" and membership == "gaussian" and firing == "product"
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
        if not bool(torch.isfinite(init).all()):
            raise ValueError("consequents must be finite")
        init = expand_to_learners(init, learners, trailing, "consequents").to(**factory)
        self.register_buffer("_initial_consequents", init, persistent=False)
        self.consequents = nn.Parameter(torch.empty_like(init))
        self.reset_parameters()

    @property
    def membership(self) -> str:
        """The name of the sets' shape."""
        return self.antecedent.shape.name

    @property
    def n_mfs(self) -> int | tuple[int, ...]:
        """Sets per input: an integer, a tuple for a grid whose inputs differ, ``R`` for a per-rule base."""
        return self.antecedent.n_mfs

    @property
    def n_rules(self) -> int:
        return self.rules.n_rules

    def reset_parameters(self) -> None:
        """Restore every parameter to its value at construction."""
        self.antecedent.reset_parameters()
        with torch.no_grad():
            self.consequents.copy_(self._initial_consequents)

    # ------------------------------------------------------------------------------------------------- the math
    def _views(self, x: Tensor, params: Mapping[str, Tensor] | None) -> dict[str, Tensor]:
        """Every parameter by name (``params`` in place of the layer's own), viewed to broadcast over ``x``."""
        own = {f"antecedent.{k}": v for k, v in self.antecedent.parameter_values().items()}
        own["consequents"] = self.consequents
        if params is not None:
            own.update({k: v for k, v in params.items() if k in own})
        return {k: view_for_input(v, self.learners, x) for k, v in own.items()}

    def _log_firing(self, x: Tensor, views: Mapping[str, Tensor]) -> Tensor:
        sets = [views[f"antecedent.{k}"] for k in self.antecedent.shape.parameters]
        log_products = self.rules(self.antecedent.shape.log_memberships(x, *sets))  # Σ_i log μ, (*, R)
        return F.log_firing(log_products, self.in_features, self.firing)

    def _output(self, x: Tensor, views: Mapping[str, Tensor], rule_mask: Tensor | None) -> Tensor:
        if self._closed_form and rule_mask is None:
            return F.tsk(x, *(views[name] for name in self.PARAMETERS), self.order)  # eqs. (10)-(14)
        firing = F.normalized_firing(self._log_firing(x, views), rule_mask)
        return F.tsk_from_firing(firing, x, views["consequents"], self.order)

    def _entry(self, x: Tensor) -> Tensor:
        """The eager entry's checks: shape, then values (refused: bool, non-finite), the learner dim, and the
        clamp of each input to the box where every log-membership is exact (see the class docstring)."""
        name = type(self).__name__
        check_input(x, self.learners, self.in_features, name)
        x = check_input_values(x, name, self.consequents.dtype)
        x = shared_input(x, self.learners)
        low, high = self.antecedent.input_box()
        return torch.clamp(x, view_for_input(low, self.learners, x), view_for_input(high, self.learners, x))

    # ---------------------------------------------------------------------------------------------- public api
    def log_firing(self, x: Tensor) -> Tensor:
        """The unnormalised log firing strengths ``(..., R)`` of the layer's firing (their softmax is
        :meth:`firing_strengths`): ``Σ_i log μ`` (product), its mean over the inputs (HTSK), ``-log(-Σ_i log μ)``
        (LogTSK)."""
        x = self._entry(x)
        return self._log_firing(x, self._views(x, None))

    def firing_strengths(self, x: Tensor, rule_mask: Tensor | None = None) -> Tensor:
        """Normalised firing strengths ``w_bar`` of eq. (12), shape ``(..., R)``; ``rule_mask`` as in
        :meth:`forward`."""
        return F.normalized_firing(self.log_firing(x), rule_mask)

    def forward(self, x: Tensor, rule_mask: Tensor | None = None, *, return_firing: bool = False
                ) -> Tensor | tuple[Tensor, Tensor]:
        """The crisp output of eq. (14) (and, on request, the normalised firing strengths).

        Args:
            x: inputs, see Shape.
            rule_mask: optional, bool or float ``>= 0`` broadcastable to ``(..., R)``: each rule's firing is
                multiplied by it before the normalisation, so a rule with mask 0 has weight 0 (DropRule).  A
                sample whose rules are all masked keeps all its rules.
            return_firing: also return ``w_bar`` ``(..., R)``.
        """
        x = self._entry(x)
        views = self._views(x, None)
        out = self._output(x, views, rule_mask)
        if not return_firing:
            return out
        if self._closed_form and rule_mask is None:
            return out, F.tsk_firing(x, views["antecedent.centers"], views["antecedent.sigmas"])
        return out, F.normalized_firing(self._log_firing(x, views), rule_mask)

    def output(self, x: Tensor, params: Mapping[str, Tensor] | None = None) -> Tensor:
        """The crisp output ``(L, *, out)`` with ``params`` (by name, as :meth:`output_and_gradients` takes them) in
        place of the layer's own: ``forward`` for pure code, without ``torch.func.functional_call``'s swapping.
        Checks shapes only (no host sync): expects finite inputs."""
        check_input(x, self.learners, self.in_features, type(self).__name__)
        return self._output(x, self._views(x, params), None)

    def output_and_gradients(self, x: Tensor, params: Mapping[str, Tensor] | None = None
                             ) -> tuple[Tensor, dict[str, Tensor]]:
        """The output ``(L, *)`` of a single-output system and the closed-form ``∂y/∂φ`` of every parameter, per
        batch element (eqs. (25), (28), (29); :func:`fuzzytorch.nn.functional.tsk_output_and_gradients`).

        Only for the paper's model (Gaussian sets, a grid, the product; one ``n_mfs`` or one per input): other
        layers have no closed form; differentiate them with autograd or ``torch.func``.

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
        if not self._closed_gradients:
            raise ValueError(f"output_and_gradients needs the closed form of Gaussian sets on a grid with the "
                             f"product firing; this TSK has rules={self.rule_base!r}, n_mfs={self.n_mfs}, "
                             f"firing={self.firing!r}, membership={self.membership!r}: use autograd or torch.func")
        x = shared_input(x, self.learners)
        if self.out_features != 1:
            raise ValueError(f"output_and_gradients needs out_features=1, this TSK has {self.out_features}")
        views = self._views(x, params)
        counts = None if self.rules.uniform else self.rules.counts
        out = F.tsk_output_and_gradients(x, *(views[name] for name in self.PARAMETERS), self.order, counts)
        return out.output, dict(zip(self.PARAMETERS, (out.centers, out.sigmas, out.consequents), strict=True))

    # ------------------------------------------------------------------------------------------------- reading
    def _one(self, tensor: Tensor, learner: int | None) -> Tensor:
        """``tensor`` of one learner (default 0 for a layer with learners), detached, on the CPU."""
        tensor = tensor.detach()
        if self.learners is not None:
            learner = 0 if learner is None else learner
            if not 0 <= learner < self.learners:
                raise ValueError(f"learner must be in [0, {self.learners - 1}], got {learner}")
            tensor = tensor[learner]
        elif learner is not None:
            raise ValueError("learner is only for layers constructed with learners=L")
        return tensor.cpu()

    def _consequents_of(self, learner: int | None, output: int) -> Tensor:
        if not 0 <= output < self.out_features:
            raise ValueError(f"output must be in [0, {self.out_features - 1}], got {output}")
        return self._one(self.consequents, learner)[:, output]

    def decision_table(self, learner: int | None = None, output: int = 0) -> DecisionTable:
        """The consequents of a grid as a labelled table (the paper's Table I layout) and IF–THEN rules.

        Args:
            learner: which system, for a layer with learners (default 0).
            output: which output.
        """
        if self.rule_base != "grid":
            raise ValueError("decision_table lays out a grid rule base; a per-rule TSK prints its rules with "
                             "rules_text()")
        values = self._consequents_of(learner, output)
        counts = self.rules.counts
        shape = counts + ((self.in_features + 1,) if self.order == 1 else ())
        return DecisionTable(
            values=values.reshape(shape),
            input_names=list(self.input_names),
            mf_labels=[default_mf_labels(m) for m in counts],
            output_name=self.output_names[output],
            order=self.order,
        )

    def rules_text(self, learner: int | None = None, output: int = 0, precision: int = 2) -> list[str]:
        """The rules in words, one a line: ``IF x1 is about 0.31 (±0.52) AND … THEN y = …``.

        A grid names its sets by label (:meth:`decision_table`'s ``rules()``, with ``precision`` decimals); a
        per-rule base describes each rule's own set on every input (:attr:`Shape.describe`).

        Args:
            learner: which system, for a layer with learners (default 0).
            output: which output.
            precision: decimals of every number.
        """
        if self.rule_base == "grid":
            return self.decision_table(learner, output).rules(precision)
        values = self._consequents_of(learner, output)
        sets = {k: self._one(v, learner) for k, v in self.antecedent.parameter_values().items()}  # (N, R) each
        describe = self.antecedent.shape.describe
        lines = []
        for rule in range(self.n_rules):
            premise = " AND ".join(
                f"{name} is {describe({k: v[i, rule].item() for k, v in sets.items()}, precision)}"
                for i, name in enumerate(self.input_names))
            consequent = _consequent_text(values[rule], self.input_names, self.order, precision)
            lines.append(f"IF {premise} THEN {self.output_names[output]} = {consequent}")
        return lines

    def extra_repr(self) -> str:
        learners = f", learners={self.learners}" if self.learners is not None else ""
        sets = f"n_mfs={self.n_mfs}, " if self.rule_base == "grid" else ""
        names = self.input_names if self.in_features <= 8 else [*self.input_names[:3], "...", self.input_names[-1]]
        return (
            f"in_features={self.in_features}, out_features={self.out_features}, rule_base={self.rule_base}, "
            f"{sets}rules={self.n_rules}, firing={self.firing}, membership={self.membership}, order={self.order}"
            f"{learners}, inputs={names}, outputs={self.output_names}"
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
            consequent = _consequent_text(grid[rule], self.input_names, self.order, precision)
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



def _consequent_text(values: Tensor, input_names: Sequence[str], order: int, precision: int) -> str:
    """A rule's consequent: ``K`` (order 0) or ``a·x + b``, each sign written once (``0.50*x1 - 0.47*x2 + 0.10``)."""
    if order == 0:
        return _number(values.item(), precision)
    *slopes, bias = values.tolist()
    terms = [f"{_number(c, precision)}*{name}" for c, name in zip(slopes, input_names, strict=True)]
    terms.append(_number(bias, precision))
    return terms[0] + "".join(f" - {t[1:]}" if t.startswith("-") else f" + {t}" for t in terms[1:])
