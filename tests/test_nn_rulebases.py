"""Rule bases beyond the grid, HTSK and LogTSK firing, the membership shapes, and the layer's input safety."""

import itertools
import math

import pytest
import torch

from fuzzytorch.nn import SHAPES, TSK, MembershipFunctions
from fuzzytorch.nn import functional as F

FIRINGS = F.FIRINGS
DOUBLE = torch.float64


def per_rule(n_inputs=3, n_rules=4, firing="product", membership="gaussian", order=0, learners=None, seed=0, **kw):
    """A per-rule TSK with random sets and consequents (float64)."""
    gen = torch.Generator().manual_seed(seed)
    lead = () if learners is None else (learners,)
    params = {name: (0.5 + torch.rand(*lead, n_inputs, n_rules, generator=gen, dtype=DOUBLE)
                     if name in SHAPES[membership].lengths
                     else torch.randn(*lead, n_inputs, n_rules, generator=gen, dtype=DOUBLE))
              for name in SHAPES[membership].parameters}
    trailing = (n_rules, 2) + ((n_inputs + 1,) if order else ())
    consequents = torch.randn(*lead, *trailing, generator=gen, dtype=DOUBLE)
    return TSK(n_inputs, 2, rules="per_rule", n_rules=n_rules, firing=firing, membership=membership, order=order,
               learners=learners, mf_params=params, consequents=consequents, dtype=DOUBLE, **kw)


# ------------------------------------------------------------------------------------------------- rule bases
def test_per_rule_at_100_inputs_is_small_and_linear_in_rules_times_inputs():
    tsk = TSK(100, 1, rules="per_rule", n_rules=64, firing="htsk")
    assert tsk.antecedent.centers.shape == tsk.antecedent.sigmas.shape == (100, 64)
    assert sum(p.numel() for p in tsk.parameters()) == 2 * 100 * 64 + 64  # centres, widths, consequents
    x = torch.randn(32, 100, generator=torch.Generator().manual_seed(0))
    y, firing = tsk(x, return_firing=True)
    y.sum().backward()
    assert y.shape == (32, 1) and torch.isfinite(y).all()
    assert all(torch.isfinite(p.grad).all() for p in tsk.parameters())
    assert firing.shape == (32, 64)
    torch.testing.assert_close(firing.sum(-1), torch.ones(32))
    learners = TSK(100, 1, rules="per_rule", n_rules=64, learners=3)
    assert learners.antecedent.centers.shape == (3, 100, 64) and learners(x.unsqueeze(0)).shape == (3, 32, 1)


@pytest.mark.parametrize("firing", FIRINGS)
def test_per_rule_output_is_the_definition(firing):
    tsk = per_rule(firing=firing, order=1)
    x = torch.tensor([[0.3, -0.2, 1.1], [2.0, 0.5, -1.0]], dtype=DOUBLE)
    c, s = tsk.antecedent.centers.detach(), tsk.antecedent.sigmas.detach()
    sums = -(((x[:, :, None] - c) / s) ** 2).sum(1)  # Σ_i log μ_i,r, (B, R)
    w = {"product": sums.exp(), "htsk": (sums / 3).exp(), "logtsk": 1 / -sums}[firing]
    w_bar = w / w.sum(-1, keepdim=True)
    k = tsk.consequents.detach()  # (R, O, N + 1)
    rule_out = (k[..., :-1] * x[:, None, None, :]).sum(-1) + k[..., -1]  # (B, R, O)
    expected = (w_bar[..., None] * rule_out).sum(1)
    torch.testing.assert_close(tsk(x), expected, rtol=1e-10, atol=1e-12)
    torch.testing.assert_close(tsk.firing_strengths(x), w_bar, rtol=1e-10, atol=1e-12)
    log_w = {"product": sums, "htsk": sums / 3, "logtsk": -torch.log(-sums)}[firing]
    torch.testing.assert_close(tsk.log_firing(x), log_w, rtol=1e-12, atol=1e-12)


def test_htsk_equals_product_for_one_input_and_is_the_mean_in_general():
    x = torch.linspace(-3, 3, 11, dtype=DOUBLE).unsqueeze(-1)
    one = {f: TSK(1, 1, 4, firing=f, dtype=DOUBLE) for f in ("product", "htsk")}
    assert torch.equal(one["htsk"].log_firing(x), one["product"].log_firing(x))
    x3 = torch.randn(5, 3, dtype=DOUBLE)
    three = {f: TSK(3, 1, 2, firing=f, dtype=DOUBLE) for f in ("product", "htsk")}
    torch.testing.assert_close(three["htsk"].log_firing(x3), three["product"].log_firing(x3) / 3, rtol=0, atol=0)


def test_logtsk_is_the_inverse_log_normalisation_and_finite_at_a_centre():
    tsk = TSK(2, 1, 2, firing="logtsk", centers=[[0.0, 1.0], [0.0, 1.0]], sigmas=[[1.0, 1.0]] * 2, dtype=DOUBLE)
    x = torch.tensor([[0.25, 0.5]], dtype=DOUBLE)
    s = tsk.rules(tsk.antecedent(x))  # Σ_i log μ, product t-norm
    torch.testing.assert_close(tsk.firing_strengths(x), (1 / -s) / (1 / -s).sum(-1, keepdim=True))
    at_centre = tsk.firing_strengths(torch.zeros(1, 2, dtype=DOUBLE))  # rule (0, 0) has Σ log μ = 0 exactly
    assert torch.isfinite(at_centre).all() and at_centre[0, 0].item() == pytest.approx(1.0)


def test_grid_with_sets_per_input_orders_rules_first_input_slowest():
    tsk = TSK(2, 1, (2, 3), ranges=[(-1, 1), (0, 4)], dtype=DOUBLE)
    assert tsk.n_rules == 6 and tsk.n_mfs == (2, 3) and tsk.antecedent.centers.shape == (2, 3)
    assert tsk.rules.rule_index.tolist() == [list(p) for p in itertools.product(range(2), range(3))]
    torch.testing.assert_close(tsk.antecedent.centers[1], torch.tensor([0.0, 2.0, 4.0], dtype=DOUBLE))
    x = torch.tensor([[0.3, 1.1], [-2.0, 5.0]], dtype=DOUBLE)
    log_mu = tsk.antecedent(x)
    expected = torch.stack([log_mu[:, 0, i] + log_mu[:, 1, j] for i, j in itertools.product(range(2), range(3))], -1)
    torch.testing.assert_close(tsk.log_firing(x), expected, rtol=0, atol=0)
    with torch.no_grad():
        tsk.consequents.copy_(torch.arange(6.0).unsqueeze(-1))
    table = tsk.decision_table()
    assert table.values.shape == (2, 3) and table.mf_labels == [["N", "P"], ["N", "Z", "P"]]
    assert table.rules(1)[5] == "IF x1 is P AND x2 is P THEN y = 5.0"
    tsk(x).sum().backward()
    assert tsk.antecedent.centers.grad[0, 2] == 0  # input 1's third set is padding: never used


def test_grid_with_sets_per_input_takes_ragged_values_and_refuses_bad_counts():
    tsk = TSK(2, 1, (2, 3), centers=[[-1.0, 1.0], [0.0, 1.0, 2.0]], sigmas=[[0.5, 0.5], [1.0, 1.0, 1.0]])
    assert tsk.antecedent.centers.tolist() == [[-1.0, 1.0, 1.0], [0.0, 1.0, 2.0]]
    with pytest.raises(ValueError, match=r"n_mfs must be an integer >= 1 or a sequence of 2 such integers"):
        TSK(2, 1, (2, 0))
    with pytest.raises(ValueError, match=r"has 2,000,000 rules \(1000 x 2000\), more than max_rules=4,096"):
        TSK(2, 1, (1000, 2000))


def test_rule_mask_removes_rules_before_the_normalisation():
    tsk = per_rule(n_rules=4)
    x = torch.randn(3, 3, dtype=DOUBLE, generator=torch.Generator().manual_seed(1))
    mask = torch.tensor([[True, False, True, False], [False, False, False, False], [True, True, True, True]])
    firing = tsk.firing_strengths(x, rule_mask=mask)
    full = tsk.firing_strengths(x)
    assert (firing[0, [1, 3]] == 0).all()
    torch.testing.assert_close(firing[0, [0, 2]], full[0, [0, 2]] / full[0, [0, 2]].sum())
    torch.testing.assert_close(firing[1:], full[1:])  # all masked: every rule kept; none masked: unchanged
    kept = tsk.consequents.detach()[[0, 2]]
    y = tsk(x[:1], rule_mask=mask[:1])
    torch.testing.assert_close(y[0], (firing[0, [0, 2], None] * kept).sum(0))
    halved = tsk.firing_strengths(x, rule_mask=torch.tensor([0.5, 1.0, 1.0, 1.0], dtype=DOUBLE))
    w = full * torch.tensor([0.5, 1.0, 1.0, 1.0], dtype=DOUBLE)
    torch.testing.assert_close(halved, w / w.sum(-1, keepdim=True))


# ---------------------------------------------------------------------------------------------------- shapes
# (shape, parameters of one set, points, memberships there), worked by hand
HAND_WORKED = [
    ("gaussian", {"centers": 0.0, "sigmas": 2.0}, [0.0, 2.0, -4.0], [1.0, math.exp(-1), math.exp(-4)]),
    ("triangular", {"centers": 0.0, "left_widths": 1.0, "right_widths": 2.0}, [0.0, -0.5, 1.0, 1.5],
     [1.0, 0.5, 0.5, 0.25]),
    ("trapezoidal", {"centers": 0.0, "plateaus": 1.0, "left_widths": 1.0, "right_widths": 2.0},
     [0.5, -1.0, -1.5, 2.0, 2.5], [1.0, 1.0, 0.5, 0.5, 0.25]),
    ("bell", {"centers": 1.0, "sigmas": 2.0, "slopes": 1.0}, [1.0, 3.0, 5.0, -1.0], [1.0, 0.5, 0.2, 0.5]),
    ("sigmoid", {"centers": 1.0, "slopes": 2.0}, [1.0, 2.0, 0.0], [0.5, 1 / (1 + math.exp(-2)), 1 / (1 + math.exp(2))]),
    ("two_sided_gaussian", {"centers": 0.0, "plateaus": 1.0, "left_widths": 1.0, "right_widths": 2.0},
     [0.5, -1.0, 1.0, -2.0, 3.0], [1.0, 1.0, 1.0, math.exp(-1), math.exp(-1)]),
]


@pytest.mark.parametrize(("shape", "values", "points", "expected"), HAND_WORKED, ids=[h[0] for h in HAND_WORKED])
def test_each_shape_at_hand_worked_points(shape, values, points, expected):
    mf = MembershipFunctions(1, 1, shape, params={k: [[v]] for k, v in values.items()}, dtype=DOUBLE)
    mu = mf.memberships(torch.tensor(points, dtype=DOUBLE).unsqueeze(-1))[:, 0, 0]
    torch.testing.assert_close(mu, torch.tensor(expected, dtype=DOUBLE), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("shape", list(SHAPES))
def test_each_shape_gradient_matches_finite_differences_away_from_its_kinks(shape):
    gen = torch.Generator().manual_seed(2)
    params = [(0.7 + torch.rand(2, 3, generator=gen, dtype=DOUBLE)).requires_grad_() if name in SHAPES[shape].lengths
              else torch.randn(2, 3, generator=gen, dtype=DOUBLE).requires_grad_()
              for name in SHAPES[shape].parameters]
    # points inside the supports and far outside them, none at a kink (a foot, a peak, a plateau's edge)
    x = torch.tensor([[0.13, -0.37], [0.61, 0.29], [-7.3, 9.1]], dtype=DOUBLE, requires_grad=True)
    assert torch.autograd.gradcheck(lambda x, *p: SHAPES[shape].log_memberships(x, *p), (x, *params))


def test_widths_are_positive_whatever_an_optimizer_does():
    mf = MembershipFunctions(1, 1, "triangular", params={"centers": [[0.0]], "left_widths": [[1.0]],
                                                          "right_widths": [[2.0]]}, dtype=DOUBLE)
    with torch.no_grad():
        mf.left_widths.fill_(-1.0)
    assert mf.memberships(torch.tensor([[-0.5]], dtype=DOUBLE)).item() == pytest.approx(0.5)


@pytest.mark.parametrize("shape", list(SHAPES))
def test_sets_spread_over_a_range_cross_at_one_half(shape):
    mf = MembershipFunctions(1, 3, shape, ranges=[(-1.0, 1.0)], dtype=DOUBLE)
    torch.testing.assert_close(mf.centers[0], torch.tensor([-1.0, 0.0, 1.0], dtype=DOUBLE))
    mu = mf.memberships(torch.tensor([[0.5]], dtype=DOUBLE))[0, 0]
    if shape == "sigmoid":  # a falling and two rising sets, 1/4 -> 3/4 across a gap
        torch.testing.assert_close(mu[2], torch.tensor(0.25, dtype=DOUBLE))
    else:
        torch.testing.assert_close(mu[1:], torch.tensor([0.5, 0.5], dtype=DOUBLE), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("firing", FIRINGS)
@pytest.mark.parametrize("shape", list(SHAPES))
@pytest.mark.parametrize("rules", ["grid", "per_rule"])
def test_far_inputs_give_finite_outputs_and_gradients(rules, shape, firing):
    kw = {"n_rules": 4} if rules == "per_rule" else {}
    tsk = TSK(2, 1, 3, rules=rules, firing=firing, membership=shape, order=1, learners=2, **kw)
    with torch.no_grad():
        tsk.consequents.normal_(generator=torch.Generator().manual_seed(3))
    x = torch.tensor([[0.2, -0.4], [50.0, -80.0], [1e4, 3.0], [-1e30, 1e30], [3e38, -3e38]]).expand(2, 5, 2)
    x = x.clone().requires_grad_()
    y = tsk(x)
    y.sum().backward()
    assert torch.isfinite(y).all() and torch.isfinite(x.grad).all()
    assert all(torch.isfinite(p.grad).all() for p in tsk.parameters())


@pytest.mark.parametrize("shape", ["triangular", "trapezoidal"])
def test_outside_every_support_the_nearest_rule_wins(shape):
    tsk = TSK(1, 1, 3, membership=shape, ranges=[(-1.0, 1.0)], consequents=[[1.0], [4.0], [7.0]], dtype=DOUBLE)
    assert tsk(torch.tensor([[1.5]], dtype=DOUBLE)).item() == pytest.approx(7.0)  # inside the last set only
    for far, nearest in ((50.0, 7.0), (-50.0, 1.0), (1e300, 7.0)):
        assert tsk(torch.tensor([[far]], dtype=DOUBLE)).item() == pytest.approx(nearest, rel=1e-9)


@pytest.mark.parametrize("order", [0, 1])
@pytest.mark.parametrize("shape", list(SHAPES))
@pytest.mark.parametrize(("rules", "firing"), [("grid", "product"), ("grid", "htsk"), ("per_rule", "logtsk"),
                                                ("per_rule", "htsk")])
def test_a_batch_of_learners_equals_a_loop_of_single_systems(rules, firing, shape, order):
    batched = per_rule(firing=firing, membership=shape, order=order, learners=3, seed=4) if rules == "per_rule" \
        else TSK(3, 2, (2, 3, 2), firing=firing, membership=shape, order=order, learners=3, center_jitter=0.3,
                 generator=torch.Generator().manual_seed(4), dtype=DOUBLE)
    with torch.no_grad():
        batched.consequents.normal_(generator=torch.Generator().manual_seed(5))
    x = torch.randn(3, 4, 3, dtype=DOUBLE, generator=torch.Generator().manual_seed(6))
    y = batched(x)
    for k in range(3):
        single = TSK(3, 2, batched.n_mfs if rules == "grid" else 3, rules=rules,
                     n_rules=batched.n_rules if rules == "per_rule" else None, firing=firing, membership=shape,
                     order=order, dtype=DOUBLE,
                     mf_params={n: v[k].detach() for n, v in batched.antecedent.parameter_values().items()},
                     consequents=batched.consequents[k].detach())
        torch.testing.assert_close(y[k], single(x[k]), rtol=1e-12, atol=1e-12)


# ----------------------------------------------------------------------------------------------- input safety
def test_huge_finite_inputs_keep_the_dominant_rule():
    tsk = TSK(1, 1, 3, consequents=[[1.0], [4.0], [7.0]])  # float32: sets at -1, 0, 1
    for value, dominant in ((1e8, 7.0), (1e16, 7.0), (1e30, 7.0), (3e38, 7.0), (-1e16, 1.0)):
        assert tsk(torch.tensor([[value]])).item() == pytest.approx(dominant), value
    double = TSK(1, 1, 3, consequents=[[1.0], [4.0], [7.0]], dtype=DOUBLE)
    for value, dominant in ((1e154, 7.0), (1.7e308, 7.0), (-1e200, 1.0)):  # z² of 1e154 overflowed to inf: NaN
        assert double(torch.tensor([[value]], dtype=DOUBLE)).item() == pytest.approx(dominant), value
    x = torch.tensor([[1e16]], requires_grad=True)
    tsk(x).sum().backward()
    assert x.grad.item() == 0  # the output saturates beyond the box where the sets are exact
    inside = torch.tensor([[0.3], [-40.0], [2000.0]])
    torch.testing.assert_close(tsk(inside), tsk.output(inside), rtol=0, atol=0)  # inside the box: unchanged


def test_bad_inputs_and_ranges_are_refused_with_the_parameter_named():
    tsk = TSK(2, 1, 3)
    for bad in (float("inf"), float("-inf"), float("nan")):
        with pytest.raises(ValueError, match="TSK inputs x must be finite"):
            tsk(torch.tensor([[0.0, bad]]))
    with pytest.raises(ValueError, match=r"TSK takes real-valued inputs, got a torch\.bool tensor"):
        tsk(torch.tensor([[True, False]]))
    torch.testing.assert_close(tsk(torch.tensor([[1, 0]])), tsk(torch.tensor([[1.0, 0.0]])))  # integers: cast
    for ranges in ([(-math.inf, 1.0), (0, 1)], [(0.0, math.nan), (0, 1)], [(1.0, 1.0), (0, 1)]):
        with pytest.raises(ValueError, match=r"ranges\[0\] must be finite with low < high"):
            TSK(2, 1, 3, ranges=ranges)
    with pytest.raises(ValueError, match="centers must be finite"):
        TSK(2, 1, 3, centers=[[0.0, math.nan, 1.0], [0.0, 1.0, 2.0]])
    with pytest.raises(ValueError, match="consequents must be finite"):
        TSK(1, 1, 2, consequents=[[0.0], [math.inf]])


def test_construction_errors_name_the_parameter():
    cases = [
        ({"rules": "cartesian"}, r"rules must be one of \('grid', 'per_rule'\)"),
        ({"firing": "min"}, r"firing must be one of \('product', 'htsk', 'logtsk'\)"),
        ({"membership": "cauchy"}, "membership must be one of"),
        ({"n_rules": 5}, "n_rules is for rules='per_rule'"),
        ({"rules": "per_rule"}, "n_rules must be an integer >= 1 for rules='per_rule', got None"),
        ({"membership": "triangular", "sigmas": [[1.0] * 3] * 2}, "membership='triangular' has no sigmas"),
        ({"membership": "bell", "mf_params": {"widths": 1.0}}, r"membership='bell' has parameters \('centers', "),
        ({"membership": "triangular", "mf_params": {"left_widths": -torch.ones(2, 3)}}, "left_widths must all be > 0"),
    ]
    for kwargs, message in cases:
        with pytest.raises(ValueError, match=message):
            TSK(2, 1, 3, **kwargs)
    with pytest.raises(ValueError, match="output_and_gradients needs the closed form"):
        TSK(2, 1, rules="per_rule", n_rules=3).output_and_gradients(torch.zeros(2))
    with pytest.raises(ValueError, match="a per-rule TSK prints its rules with rules_text"):
        TSK(2, 1, rules="per_rule", n_rules=3).decision_table()


# ---------------------------------------------------------------------------------------------------- reading
def test_a_per_rule_system_prints_its_rules_in_words_and_its_shape():
    tsk = TSK(2, 1, rules="per_rule", n_rules=2, order=1, centers=[[0.31, -1.0], [2.0, 0.5]],
              sigmas=[[0.52, 1.0], [0.25, 2.0]], consequents=[[[0.5, -0.25, 1.0]], [[0.0, 0.0, -2.0]]],
              input_names=["age", "dose"], output_names=["risk"])
    assert tsk.rules_text() == [
        "IF age is about 0.31 (±0.52) AND dose is about 2.00 (±0.25) THEN risk = 0.50*age - 0.25*dose + 1.00",
        "IF age is about -1.00 (±1.00) AND dose is about 0.50 (±2.00) THEN risk = 0.00*age + 0.00*dose - 2.00",
    ]
    tri = TSK(1, 1, rules="per_rule", n_rules=1, membership="triangular", mf_params={
        "centers": [[0.5]], "left_widths": [[1.0]], "right_widths": [[2.0]]})
    assert tri.rules_text(precision=1) == ["IF x1 is about 0.5 (from -0.5 to 2.5) THEN y = 0.0"]
    text = str(TSK(100, 3, rules="per_rule", n_rules=64, firing="htsk", membership="bell", learners=2))
    for fragment in ["rule_base=per_rule", "rules=64", "firing=htsk", "membership=bell", "learners=2", "'x100'"]:
        assert fragment in text
    assert TSK(2, 1, 3).rules_text(precision=1)[0] == "IF x1 is N AND x2 is N THEN y = 0.0"


@pytest.mark.slow
@pytest.mark.parametrize(("shape", "firing"), [("triangular", "logtsk"), ("gaussian", "htsk")])
def test_the_per_rule_layer_compiles_as_one_graph(shape, firing):
    tsk = TSK(5, 2, rules="per_rule", n_rules=4, firing=firing, membership=shape, order=1, learners=3)
    with torch.no_grad():
        tsk.consequents.normal_(generator=torch.Generator().manual_seed(7))
    x = torch.randn(3, 8, 5, generator=torch.Generator().manual_seed(8))
    compiled = torch.compile(tsk, fullgraph=True, dynamic=False)  # no value check, no branch on a value
    torch.testing.assert_close(compiled(x), tsk(x), rtol=1e-5, atol=1e-6)
