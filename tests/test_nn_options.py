"""The layers in other models: a rule cap, a seeded per-learner start, inputs shared by every learner, clean rules."""

from __future__ import annotations

import time

import pytest
import torch

from fuzzytorch.nn import TSK, GaussianMF, GridRuleBase


@pytest.mark.parametrize(("n_inputs", "n_mfs", "rules"), [(8, 20, "25,600,000,000"), (6, 5, "15,625")])
def test_a_grid_above_max_rules_is_refused_before_anything_is_built(n_inputs, n_mfs, rules):
    start = time.perf_counter()
    for build in (lambda: TSK(n_inputs, 1, n_mfs), lambda: GridRuleBase(n_inputs, n_mfs)):
        with pytest.raises(ValueError) as info:
            build()
        assert f"has {rules} rules ({n_mfs}**{n_inputs}), more than max_rules=4,096; pass " \
               f"max_rules={rules.replace(',', '')} (or None) to build it anyway" in str(info.value)
    assert time.perf_counter() - start < 1.0  # TSK(8, 1, 20) used to build until the OOM killer came


def test_max_rules_overrides_the_cap():
    assert TSK(6, 1, 5, max_rules=15625).n_rules == 15625
    assert TSK(4, 1, 8, max_rules=None).n_rules == 4096
    assert TSK(2, 1, 64).n_rules == 4096  # at the cap is fine
    with pytest.raises(ValueError, match="max_rules must be an integer >= 1 or None, got 0"):
        TSK(2, 1, 3, max_rules=0)


def _jittered(seed: int, dtype=torch.float64, learners=4) -> TSK:
    return TSK(2, 1, 3, learners=learners, ranges=[(-1, 1), (-2, 2)], center_jitter=0.3, dtype=dtype,
               generator=torch.Generator().manual_seed(seed))


def test_a_seeded_jitter_starts_every_learner_elsewhere_and_keeps_the_sets_in_order():
    base = TSK(2, 1, 3, learners=4, ranges=[(-1, 1), (-2, 2)]).antecedent.centers.detach()
    centers = _jittered(0).antecedent.centers.detach()
    assert all(not torch.equal(centers[i], centers[j]) for i in range(4) for j in range(i))  # all apart
    gaps = torch.tensor([1.0, 2.0], dtype=torch.float64).view(1, 2, 1)  # neighbouring centres' spacing per input
    assert bool(((centers - base).abs() <= 0.3 * gaps).all()) and bool(((centers - base).abs() > 0).all())
    assert bool((centers.diff(dim=-1) > 0).all())  # N < Z < P on every input of every learner
    torch.testing.assert_close(_jittered(0).antecedent.centers, centers, rtol=0, atol=0)  # a seed is a start
    assert not torch.equal(_jittered(1).antecedent.centers.detach(), centers)
    torch.testing.assert_close(_jittered(0, torch.float32).antecedent.centers.detach(), centers.float())
    tsk = _jittered(0)
    with torch.no_grad():
        tsk.antecedent.centers.zero_()
    tsk.reset_parameters()  # back to the jittered start, not the plain grid
    torch.testing.assert_close(tsk.antecedent.centers.detach(), centers, rtol=0, atol=0)
    single = GaussianMF(2, 3, center_jitter=0.3, generator=torch.Generator().manual_seed(0))
    assert single.centers.shape == (2, 3) and not torch.equal(single.centers, GaussianMF(2, 3).centers)


@pytest.mark.parametrize("jitter", [-0.1, 0.5, float("nan")])
def test_center_jitter_out_of_range_is_refused(jitter):
    with pytest.raises(ValueError, match=r"center_jitter must be in \[0, 0.5\)"):
        GaussianMF(2, 3, learners=2, center_jitter=jitter)


def test_an_input_without_a_learner_dim_goes_to_every_learner():
    tsk = _jittered(0, learners=3)
    with torch.no_grad():
        tsk.consequents.copy_(torch.randn(tsk.consequents.shape, generator=torch.Generator().manual_seed(1)))
    x = torch.randn(5, 2, dtype=torch.float64)
    per_learner = x.expand(3, 5, 2)
    torch.testing.assert_close(tsk(x.unsqueeze(0)), tsk(per_learner), rtol=0, atol=0)  # (1, 5, 2) -> (3, 5, 1)
    torch.testing.assert_close(tsk(x[0]), tsk(per_learner[:, 0]), rtol=0, atol=0)  # (2,) -> (3, 1)
    torch.testing.assert_close(tsk.antecedent(x.unsqueeze(0)), tsk.antecedent(per_learner), rtol=0, atol=0)
    torch.testing.assert_close(tsk.firing_strengths(x[0]), tsk.firing_strengths(per_learner[:, 0]), rtol=0, atol=0)
    shared, grads = tsk.output_and_gradients(x[0])
    expanded, expected = tsk.output_and_gradients(per_learner[:, 0])
    torch.testing.assert_close(shared, expanded, rtol=0, atol=0)
    for name in expected:
        torch.testing.assert_close(grads[name], expected[name], rtol=0, atol=0, msg=name)
    with pytest.raises(ValueError, match=r"or \(1, \*, 2\) for inputs shared by every learner \(x.unsqueeze\(0\)\), "
                                         r"got \(5, 2\)"):
        tsk(x)  # ambiguous with a batch of 3 rows, so a batch shares only with its leading 1


def test_rules_print_each_sign_once_and_never_minus_zero():
    consequents = torch.tensor([[[0.5, -0.4697, 0.1]], [[-0.1, 0.2, -0.00001]], [[0.0, 0.0, 0.0]], [[1.0, 1.0, -2.0]]])
    rules = TSK(2, 1, 2, order=1, consequents=consequents).decision_table().rules()
    assert rules[0] == "IF x1 is N AND x2 is N THEN y = 0.5000*x1 - 0.4697*x2 + 0.1000"
    assert rules[1] == "IF x1 is N AND x2 is P THEN y = -0.1000*x1 + 0.2000*x2 + 0.0000"
    assert rules[3] == "IF x1 is P AND x2 is P THEN y = 1.0000*x1 + 1.0000*x2 - 2.0000"
    assert not any("+ -" in r or "-0.0000" in r for r in rules)
    table = TSK(2, 1, 2, consequents=torch.tensor([[-0.00001], [0.3], [-0.4697], [1.0]])).decision_table()
    assert "-0.0000" not in str(table) + table.to_markdown() + "".join(table.rules())
    assert "-0.4697" in str(table)


@pytest.mark.parametrize("module", ["fuzzytorch.nn.tsk", "fuzzytorch.nn.membership"])
def test_the_docstring_examples_run(module):
    import doctest
    import importlib

    failures, tried = doctest.testmod(importlib.import_module(module), extraglobs={"torch": torch})
    assert tried > 0 and failures == 0
