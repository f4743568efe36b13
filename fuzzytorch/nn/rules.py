"""Grid rule bases: every combination of one fuzzy set per input, product t-norm (eq. (11))."""

from __future__ import annotations

import itertools

import torch
from torch import Tensor, nn

from . import functional as F

# The default cap on a grid's rules: a grid grows as n_mfs ** in_features (6 inputs x 5 sets: 15,625 rules; 8 x 20:
# 2.56e10, more memory than a machine has), and every rule costs memory and time in every call.
MAX_RULES = 4096


def check_rule_count(in_features: int, n_mfs: int, max_rules: int | None) -> None:
    """Raise a ``ValueError`` that names ``max_rules`` when ``n_mfs ** in_features`` exceeds it (None: no cap)."""
    if max_rules is not None and (not isinstance(max_rules, int) or max_rules < 1):
        raise ValueError(f"max_rules must be an integer >= 1 or None, got {max_rules!r}")
    rules = n_mfs**in_features
    if max_rules is not None and rules > max_rules:
        raise ValueError(f"a grid of {in_features} inputs with {n_mfs} sets each has {rules:,} rules ({n_mfs}**"
                         f"{in_features}), more than max_rules={max_rules:,}; pass max_rules={rules} (or None) to "
                         "build it anyway (memory and time grow with the rules), or use fewer sets or inputs")


class GridRuleBase(nn.Module):
    r"""All ``M ** N`` rules that pick one of ``M`` sets on each of ``N`` inputs (the paper's Fig. 2).

    Rule ``r`` uses set ``rule_index[r, i]`` on input ``i``; rules are ordered with the first input varying
    slowest, so a zero-order consequent vector reshaped to ``(M,) * N`` is the paper's decision table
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
        n_mfs: sets per input ``M``.
        max_rules: refuse (``ValueError``) a grid of more rules than this (default :data:`MAX_RULES`; None: no cap).

    Shape:
        - Input: log-memberships ``(*, N, M)``.
        - Output: ``(*, R)`` with ``R = M ** N``.
    """

    rule_index: Tensor
    input_index: Tensor

    def __init__(self, in_features: int, n_mfs: int, max_rules: int | None = MAX_RULES) -> None:
        super().__init__()
        if not isinstance(in_features, int) or in_features < 1:
            raise ValueError(f"in_features must be an integer >= 1, got {in_features!r}")
        if not isinstance(n_mfs, int) or n_mfs < 1:
            raise ValueError(f"n_mfs must be an integer >= 1, got {n_mfs!r}")
        check_rule_count(in_features, n_mfs, max_rules)
        self.in_features = in_features
        self.n_mfs = n_mfs
        table = list(itertools.product(range(n_mfs), repeat=in_features))
        rule_index = torch.tensor(table, dtype=torch.long).view(len(table), in_features)
        self.register_buffer("rule_index", rule_index)
        self.register_buffer("input_index", torch.arange(in_features).expand_as(rule_index).clone())

    @property
    def n_rules(self) -> int:
        return self.rule_index.shape[0]

    def forward(self, log_memberships: Tensor) -> Tensor:
        """Log firing strengths ``log w_r`` of eq. (11), shape ``(*, R)``."""
        if log_memberships.shape[-2:] != (self.in_features, self.n_mfs):
            raise ValueError(
                f"GridRuleBase expects log-memberships of shape (*, {self.in_features}, {self.n_mfs}), "
                f"got {tuple(log_memberships.shape)}"
            )
        return F.grid_log_firing(log_memberships)  # eq. (11), log domain; rule r uses rule_index[r]

    def normalized(self, log_memberships: Tensor) -> Tensor:
        """Normalised firing strengths of eq. (12), a softmax over the log firing strengths."""
        return torch.softmax(self(log_memberships), dim=-1)  # eq. (12)

    def incidence(self, dtype: torch.dtype | None = None) -> Tensor:
        """One-hot ``(R, N * M)`` matrix: entry ``(r, i * M + j)`` is 1 when rule ``r`` uses set ``j`` of input ``i``.

        ``S @ incidence`` sums a per-rule quantity over the rules that share each set; the closed-form
        gradients of eqs. (28)–(29) need exactly that, since the sets are shared by the rules (Fig. 2).
        """
        flat = self.input_index * self.n_mfs + self.rule_index
        eye = torch.zeros(self.n_rules, self.in_features * self.n_mfs, dtype=dtype, device=flat.device)
        return eye.scatter_(1, flat, 1.0)

    def extra_repr(self) -> str:
        return f"in_features={self.in_features}, n_mfs={self.n_mfs}, rules={self.n_rules}, t_norm=product"
