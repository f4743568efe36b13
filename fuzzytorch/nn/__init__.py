"""Differentiable fuzzy inference layers, knowing nothing of RL or games.

- :class:`TSK`: zero- or first-order Takagi–Sugeno–Kang system (eqs. (13)–(14)), built from the three parts below:
  ``TSK(in_features, out_features, n_mfs, rules=..., n_rules=..., firing=..., membership=..., order=...)``.
- Sets (:class:`MembershipFunctions`, :data:`SHAPES`): Gaussian (:class:`GaussianMF`, eq. (10)), triangular,
  trapezoidal, generalised bell, sigmoid, two-sided Gaussian; each returns log-memberships, finite for every finite
  input, with positive widths ``|w| + eps``.
- Rule bases: :class:`GridRuleBase`, every combination of one set per input (eq. (11); ``n_mfs`` one integer or
  one per input), and :class:`PerRuleBase`, each rule its own set on every input, so that ``R`` is free of ``N``
  and memory and time are linear in ``R × N``.
- Firing (:func:`fuzzytorch.nn.functional.log_firing`): the product (the paper's), HTSK (the geometric mean of the
  memberships, for many inputs), LogTSK (inverse-log normalisation); always normalised by a softmax over
  log-domain scores (eq. (12) without 0/0), with an optional rule mask (DropRule).
- :mod:`fuzzytorch.nn.functional`: every equation once, and the closed-form output gradients (eqs. (25), (28),
  (29)) of the paper's model (Gaussian sets, a grid, the product).

Every layer takes ``learners=L`` to hold ``L`` independent systems as a leading dim of every parameter.
"""

from .membership import SHAPES, GaussianMF, MembershipFunctions, Shape, default_mf_labels
from .rules import GridRuleBase, PerRuleBase
from .tsk import RULE_BASES, TSK, DecisionTable

__all__ = ["RULE_BASES", "SHAPES", "TSK", "DecisionTable", "GaussianMF", "GridRuleBase", "MembershipFunctions",
           "PerRuleBase", "Shape", "default_mf_labels"]
