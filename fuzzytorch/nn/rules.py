"""Rule bases: which set of each input every rule uses, and the product t-norm over them (eq. (11)).

- :class:`GridRuleBase`: every combination of one set per input (the paper's Fig. 2), ``R = Π_i M_i``.
- :class:`PerRuleBase`: each rule has its own set on every input (one rule per cluster), ``R`` free of ``N``.

Both map log-memberships ``(*, N, S)`` to the rules' sums of log-memberships ``(*, R)`` (the product t-norm in the
log domain); :func:`fuzzytorch.nn.functional.log_firing` turns those into product, HTSK or LogTSK firing.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

from . import functional as F
from .membership import _counts

# The default cap on a grid's rules: a grid grows as n_mfs ** in_features (6 inputs x 5 sets: 15,625 rules; 8 x 20:
# 2.56e10, more memory than a machine has), and every rule costs memory and time in every call.
MAX_RULES = 4096


def check_rule_count(in_features: int, n_mfs: int | Sequence[int], max_rules: int | None) -> None:
    """Raise a ``ValueError`` that names ``max_rules`` when the grid's ``Π n_mfs`` rules exceed it (None: no cap)."""
    if max_rules is not None and (not isinstance(max_rules, int) or max_rules < 1):
        raise ValueError(f"max_rules must be an integer >= 1 or None, got {max_rules!r}")
    counts = _counts(in_features, n_mfs)
    rules = math.prod(counts)
    if max_rules is not None and rules > max_rules:
        uniform = len(set(counts)) == 1
        formula = f"{counts[0]}**{in_features}" if uniform else " x ".join(map(str, counts))
        sets = f"{counts[0]} sets each" if uniform else f"n_mfs={counts}"
        raise ValueError(f"a grid of {in_features} inputs with {sets} has {rules:,} rules ({formula}), "
                         f"more than max_rules={max_rules:,}; pass max_rules={rules} (or None) to build it anyway "
                         "(memory and time grow with the rules), use fewer sets or inputs, or "
                         "rules='per_rule' (n_rules free of the inputs)")


class GridRuleBase(nn.Module):
    r"""All ``Π_i M_i`` rules that pick one of ``M_i`` sets on each input ``i`` (the paper's Fig. 2).

    Rule ``r`` uses set ``rule_index[r, i]`` on input ``i``; rules are ordered with the first input varying
    slowest, so a zero-order consequent vector reshaped to ``(M_1, …, M_N)`` is the paper's decision table
    (Table I: rows are the first input, columns the second).  The firing strength is the product t-norm,
    computed as a sum of log-memberships so that it never underflows:

    .. math:: \log \omega_r = \sum_i \log \mu_{i, \text{rule\_index}[r, i]}(x_i)  \quad \text{eq. (11)}

    and normalised by a softmax, which is eq. (12) without the 0/0 that a raw product gives far from every
    centre.  The rule table ``rule_index`` is an integer buffer (it names each rule's sets, for decision tables and
    :meth:`incidence`); the sums themselves are one broadcast add per input
    (:func:`fuzzytorch.nn.functional.grid_log_firing`), never a Python loop over rules, which gives the same
    numbers as gathering by the table and compiles to loops that vectorise over the batch.

    Args:
        in_features: number of inputs ``N``.
        n_mfs: sets per input, ``M`` for every input or one ``M_i`` per input (e.g. ``(3, 5)``: 15 rules).
        max_rules: refuse (``ValueError``) a grid of more rules than this (default :data:`MAX_RULES`; None: no cap).

    Shape:
        - Input: log-memberships ``(*, N, max(M_i))``.
        - Output: ``(*, R)`` with ``R = Π_i M_i``.
    """

    rule_index: Tensor
    input_index: Tensor

    def __init__(self, in_features: int, n_mfs: int | Sequence[int], max_rules: int | None = MAX_RULES) -> None:
        super().__init__()
        if not isinstance(in_features, int) or isinstance(in_features, bool) or in_features < 1:
            raise ValueError(f"in_features must be an integer >= 1, got {in_features!r}")
        counts = _counts(in_features, n_mfs)
        check_rule_count(in_features, counts, max_rules)
        self.in_features = in_features
        self.counts = counts
        self.uniform = len(set(counts)) == 1
        self.n_mfs = counts[0] if self.uniform else counts
        table = list(itertools.product(*(range(m) for m in counts)))
        rule_index = torch.tensor(table, dtype=torch.long).view(len(table), in_features)
        self.register_buffer("rule_index", rule_index)
        self.register_buffer("input_index", torch.arange(in_features).expand_as(rule_index).clone())

    @property
    def n_rules(self) -> int:
        return self.rule_index.shape[0]

    @property
    def n_sets(self) -> int:
        """Sets held per input (``max(M_i)``): the last dim of the log-memberships this rule base takes."""
        return max(self.counts)

    def forward(self, log_memberships: Tensor) -> Tensor:
        """Log firing strengths ``log w_r`` of eq. (11), shape ``(*, R)``."""
        if log_memberships.shape[-2:] != (self.in_features, self.n_sets):
            raise ValueError(
                f"GridRuleBase expects log-memberships of shape (*, {self.in_features}, {self.n_sets}), "
                f"got {tuple(log_memberships.shape)}"
            )
        # eq. (11), log domain; rule r uses rule_index[r]
        return F.grid_log_firing(log_memberships, None if self.uniform else self.counts)

    def normalized(self, log_memberships: Tensor) -> Tensor:
        """Normalised firing strengths of eq. (12), a softmax over the log firing strengths."""
        return F.normalized_firing(self(log_memberships))  # eq. (12)

    def incidence(self, dtype: torch.dtype | None = None) -> Tensor:
        """One-hot ``(R, N * S)`` matrix: entry ``(r, i * S + j)`` is 1 when rule ``r`` uses set ``j`` of input ``i``
        (``S = max(M_i)``).

        ``S @ incidence`` sums a per-rule quantity over the rules that share each set; the closed-form
        gradients of eqs. (28)–(29) need exactly that, since the sets are shared by the rules (Fig. 2).
        """
        flat = self.input_index * self.n_sets + self.rule_index
        eye = torch.zeros(self.n_rules, self.in_features * self.n_sets, dtype=dtype, device=flat.device)
        return eye.scatter_(1, flat, 1.0)

    def extra_repr(self) -> str:
        return f"in_features={self.in_features}, n_mfs={self.n_mfs}, rules={self.n_rules}, t_norm=product"


class PerRuleBase(nn.Module):
    r"""``R`` rules, each with its own set on every input: rule ``r`` uses set ``r`` of each input.

    .. math:: \log \omega_r = \sum_i \log \mu_{i, r}(x_i)

    The rule count is free of the number of inputs, and memory and time are linear in ``N × R``
    (PyTSK's ``AntecedentGMF``, highFIS's one rule per cluster): a clustering of the data into ``R`` clusters
    gives each rule its centre on every input.  ``rule_index[r, i] = r``.

    Args:
        in_features: number of inputs ``N``.
        n_rules: number of rules ``R``.

    Shape:
        - Input: log-memberships ``(*, N, R)``.
        - Output: ``(*, R)``.
    """

    rule_index: Tensor

    def __init__(self, in_features: int, n_rules: int) -> None:
        super().__init__()
        if not isinstance(in_features, int) or isinstance(in_features, bool) or in_features < 1:
            raise ValueError(f"in_features must be an integer >= 1, got {in_features!r}")
        if not isinstance(n_rules, int) or isinstance(n_rules, bool) or n_rules < 1:
            raise ValueError(f"n_rules must be an integer >= 1 for rules='per_rule', got {n_rules!r}")
        self.in_features = in_features
        self.register_buffer("rule_index", torch.arange(n_rules).unsqueeze(1).expand(n_rules, in_features).clone())

    @property
    def n_rules(self) -> int:
        return self.rule_index.shape[0]

    @property
    def n_sets(self) -> int:
        """Sets held per input: one per rule."""
        return self.n_rules

    def forward(self, log_memberships: Tensor) -> Tensor:
        """Log firing strengths ``Σ_i log μ_{i,r}(x_i)``, shape ``(*, R)``."""
        if log_memberships.shape[-2:] != (self.in_features, self.n_rules):
            raise ValueError(f"PerRuleBase expects log-memberships of shape (*, {self.in_features}, "
                             f"{self.n_rules}), got {tuple(log_memberships.shape)}")
        return F.per_rule_log_firing(log_memberships)

    def extra_repr(self) -> str:
        return f"in_features={self.in_features}, rules={self.n_rules}, t_norm=product"
