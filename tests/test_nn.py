"""The fuzzy layers against the paper's closed forms, and the properties a user relies on."""

import math

import numpy as np
import pytest
import torch

from fuzzytorch import paper
from fuzzytorch.nn import TSK, GaussianMF, GridRuleBase
from fuzzytorch.nn import functional as F


def closed_form(x, centers, sigmas, consequents):
    """Eqs. (12), (14), (25), (28), (29) written out rule by rule in numpy (float64).

    Normalised firing strengths use the max-shift of log firing strengths, which is eq. (12) exactly and stays
    finite far from every centre (where the raw products of eq. (11) underflow).
    """
    n_mfs = centers.shape[1]
    rules = [(i, j) for i in range(n_mfs) for j in range(n_mfs)]
    log_w = np.array([-((x[0] - centers[0, i]) / sigmas[0, i]) ** 2 - ((x[1] - centers[1, j]) / sigmas[1, j]) ** 2
                      for i, j in rules])
    w_bar = np.exp(log_w - log_w.max())
    w_bar /= w_bar.sum()
    y = float((w_bar * consequents).sum())
    d_m = np.zeros_like(centers)
    d_s = np.zeros_like(sigmas)
    for rule, sets in enumerate(rules):
        for inp, mf in enumerate(sets):
            common = (consequents[rule] - y) * w_bar[rule]  # (K_l - Q) w_l / sum w
            d_s[inp, mf] += common * 2 * (x[inp] - centers[inp, mf]) ** 2 / sigmas[inp, mf] ** 3  # eq. (28)
            d_m[inp, mf] += common * 2 * (x[inp] - centers[inp, mf]) / sigmas[inp, mf] ** 2  # eq. (29)
    return y, d_m, d_s, w_bar  # eq. (25): dQ/dK_l = w_bar_l


def random_tsk(gen, dtype=torch.float64, learners=None):
    shape = (2, 3) if learners is None else (learners, 2, 3)
    centers = torch.tensor([[-1.0, 0.0, 1.0], [-2.0, 0.0, 2.0]], dtype=dtype) + 0.3 * torch.randn(
        shape, generator=gen, dtype=dtype)
    sigmas = 0.4 + torch.rand(shape, generator=gen, dtype=dtype)
    consequents = torch.randn((*shape[:-2], 9, 1), generator=gen, dtype=dtype)
    return TSK(2, 1, 3, learners=learners, centers=centers, sigmas=sigmas, consequents=consequents, dtype=dtype)


POINTS = [(0.1, -0.3), (0.9, 1.7), (-2.5, 3.0), (8.0, -12.0), (40.0, 0.2), (-60.0, -75.0), (3.3, 150.0)]


@pytest.mark.parametrize("point", POINTS)
def test_autograd_matches_closed_form_eqs_25_28_29(point):
    gen = torch.Generator().manual_seed(abs(hash(point)) % 2**31)
    tsk = random_tsk(gen)
    x = torch.tensor(point, dtype=torch.float64)
    y = tsk(x).squeeze()
    y.backward()
    ref_y, d_m, d_s, d_k = closed_form(
        x.numpy(), tsk.antecedent.centers.detach().numpy(), tsk.antecedent.sigmas.detach().numpy(),
        tsk.consequents.detach().numpy()[:, 0],
    )
    assert y.item() == pytest.approx(ref_y, abs=1e-10)
    np.testing.assert_allclose(tsk.consequents.grad.numpy()[:, 0], d_k, rtol=0, atol=1e-10)
    np.testing.assert_allclose(tsk.antecedent.centers.grad.numpy(), d_m, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(tsk.antecedent.sigmas.grad.numpy(), d_s, rtol=1e-10, atol=1e-10)


def test_functional_closed_form_matches_autograd_batched():
    gen = torch.Generator().manual_seed(3)
    tsk = random_tsk(gen, learners=6)
    x = torch.tensor([[0.1, -0.3], [0.9, 1.7], [-2.5, 3.0], [8.0, -12.0], [40.0, 0.2], [-60.0, -75.0]],
                     dtype=torch.float64)
    y = tsk(x).squeeze(-1)
    y.sum().backward()
    out, grads = tsk.output_and_gradients(x)
    torch.testing.assert_close(out, y.detach(), rtol=0, atol=1e-12)
    torch.testing.assert_close(grads["consequents"], tsk.consequents.grad, rtol=0, atol=1e-12)
    torch.testing.assert_close(grads["antecedent.centers"], tsk.antecedent.centers.grad, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(grads["antecedent.sigmas"], tsk.antecedent.sigmas.grad, rtol=1e-12, atol=1e-12)
    # with other parameter values passed by name (the functional form agents use)
    moved = {"consequents": tsk.consequents.detach() + 1.0}
    torch.testing.assert_close(tsk.output_and_gradients(x, moved)[0], out + 1.0, rtol=0, atol=1e-12)


def _reference_tsk(x, centers, sigmas, consequents, order):
    """The same system by plain autograd on an index-gathered rule table (no closed form anywhere)."""
    n, m = centers.shape[-2:]
    rules = GridRuleBase(n, m)
    log_mu = -(((x.unsqueeze(-1) - centers) / (sigmas.abs() + torch.finfo(sigmas.dtype).eps)) ** 2)
    firing = torch.softmax(log_mu[..., rules.input_index, rules.rule_index].sum(-1), dim=-1)
    if order == 0:
        rule_out = consequents
    else:
        x1 = torch.cat([x, torch.ones_like(x[..., :1])], -1)
        rule_out = (consequents * x1[..., None, None, :]).sum(-1)
    return (firing.unsqueeze(-1) * rule_out).sum(-2)


@pytest.mark.parametrize(("n_inputs", "n_mfs", "outputs", "order"), [(2, 3, 1, 0), (3, 3, 2, 0), (2, 5, 1, 1),
                                                                       (3, 2, 3, 1), (1, 4, 1, 0)])
def test_closed_form_backward_equals_autograd_for_every_argument(n_inputs, n_mfs, outputs, order):
    """F.tsk's backward (the closed form) against autograd through the textbook construction: inputs,
    centres, widths (one negative: |σ| is used and sign(σ) enters eq. (28)), consequents, batch broadcasting."""
    gen = torch.Generator().manual_seed(n_inputs * 10 + n_mfs + order)
    f64 = {"dtype": torch.float64, "generator": gen}
    x = torch.randn(4, 5, n_inputs, **f64) * 2
    centers = torch.randn(4, 1, n_inputs, n_mfs, **f64)
    sigmas = torch.rand(4, 1, n_inputs, n_mfs, **f64) + 0.3
    sigmas[0, 0, 0, 0] *= -1
    trailing = (n_mfs**n_inputs, outputs) + ((n_inputs + 1,) if order else ())
    consequents = torch.randn(4, 1, *trailing, **f64)
    args = [t.clone().requires_grad_() for t in (x, centers, sigmas, consequents)]
    ref_args = [t.clone().requires_grad_() for t in (x, centers, sigmas, consequents)]
    weights = torch.randn(4, 5, outputs, **f64)
    y = F.tsk(*args, order=order)
    ref = _reference_tsk(*ref_args, order=order)
    torch.testing.assert_close(y, ref, rtol=0, atol=1e-12)
    (y * weights).sum().backward()
    (ref * weights).sum().backward()
    for a, b in zip(args, ref_args, strict=True):
        torch.testing.assert_close(a.grad, b.grad, rtol=1e-10, atol=1e-12)
    if outputs == 1:
        single = F.tsk_output_and_gradients(x, centers, sigmas, consequents, order)
        torch.testing.assert_close(single.output, ref.detach().squeeze(-1), rtol=0, atol=1e-12)
        sample = torch.autograd.grad(ref_args and _reference_tsk(x[1, 2], centers[1, 0], sigmas[1, 0].detach(),
                                                                  ref_args[3][1, 0], order).sum(), ref_args[3])[0]
        torch.testing.assert_close(single.consequents[1, 2], sample[1, 0], rtol=1e-10, atol=1e-12)


def test_functional_tsk_has_the_layers_numbers_under_torch_func():
    gen = torch.Generator().manual_seed(11)
    tsk = random_tsk(gen, learners=3)
    x = torch.randn(3, 2, generator=gen, dtype=torch.float64)
    params = {k: v.detach() for k, v in tsk.named_parameters()}
    grads = torch.func.grad(lambda p: torch.func.functional_call(tsk, p, (x,)).sum())(params)
    _, closed = tsk.output_and_gradients(x)
    for name, g in grads.items():
        torch.testing.assert_close(g, closed[name], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_far_inputs_give_finite_outputs_and_gradients(dtype):
    gen = torch.Generator().manual_seed(0)
    tsk = random_tsk(gen, dtype=dtype)
    x = torch.tensor([[1e4, 1e4], [-1e4, 1e4], [1e4, -1e-6], [-1e4, 0.5], [1e-30, -1e4]], dtype=dtype)
    y = tsk(x)
    y.sum().backward()
    assert torch.isfinite(y).all()
    for p in tsk.parameters():
        assert torch.isfinite(p.grad).all()
    # Far out, the normalised weighted average tends to the consequent of the rule whose log firing strength
    # is largest (no 0/0): for x = (1e4, 1e4) that is the set with the largest -((x - m) / s)^2 on each input.
    k = tsk.consequents.detach()[:, 0].view(3, 3)
    log_mu = tsk.antecedent(x[0]).detach()
    nearest = k[log_mu[0].argmax(), log_mu[1].argmax()]
    assert y[0, 0].item() == pytest.approx(nearest.item(), rel=1e-5)


def test_raw_product_would_underflow_where_log_domain_does_not():
    # x = 10, sigma = 0.5: each membership is exp(-400) = 0 in float32, so eq. (9) as printed gives 0/0.
    mf = GaussianMF(1, 2, centers=[[0.0, 1.0]], sigmas=[[0.5, 0.5]], dtype=torch.float32)
    assert (mf.memberships(torch.tensor([[10.0]])) == 0).all()
    tsk = TSK(1, 1, 2, centers=[[0.0, 1.0]], sigmas=[[0.5, 0.5]], consequents=[[-1.0], [1.0]],
              dtype=torch.float32)
    assert tsk(torch.tensor([[10.0]])).item() == pytest.approx(1.0)


def test_batch_of_learners_equals_loop_of_single_systems():
    gen = torch.Generator().manual_seed(1)
    batched = random_tsk(gen, learners=5)
    x = torch.randn(5, 7, 2, generator=gen, dtype=torch.float64) * 3
    out = batched(x)
    out.sum().backward()
    for k in range(5):
        single = TSK(2, 1, 3, centers=batched.antecedent.centers[k].detach(),
                     sigmas=batched.antecedent.sigmas[k].detach(),
                     consequents=batched.consequents[k].detach(), dtype=torch.float64)
        ref = single(x[k])
        ref.sum().backward()
        torch.testing.assert_close(out[k], ref, rtol=0, atol=0)
        torch.testing.assert_close(batched.consequents.grad[k], single.consequents.grad, rtol=0, atol=0)
        torch.testing.assert_close(batched.antecedent.centers.grad[k], single.antecedent.centers.grad,
                                   rtol=0, atol=1e-15)
        torch.testing.assert_close(batched.antecedent.sigmas.grad[k], single.antecedent.sigmas.grad,
                                   rtol=0, atol=1e-15)


def test_learners_never_interact():
    gen = torch.Generator().manual_seed(2)
    tsk = random_tsk(gen, learners=3)
    x = torch.randn(3, 2, generator=gen, dtype=torch.float64)
    tsk(x)[1].sum().backward()
    assert (tsk.consequents.grad[[0, 2]] == 0).all()
    assert (tsk.antecedent.centers.grad[[0, 2]] == 0).all()
    assert (tsk.consequents.grad[1] != 0).any()


def test_compile_fullgraph_matches_eager():
    gen = torch.Generator().manual_seed(4)
    tsk = random_tsk(gen, dtype=torch.float32, learners=4)
    x = torch.randn(4, 8, 2, generator=gen) * 2
    compiled = torch.compile(tsk, fullgraph=True, dynamic=False)
    torch.testing.assert_close(compiled(x), tsk(x), rtol=1e-5, atol=1e-6)


def test_torch_func_gradients_match_module_autograd():
    gen = torch.Generator().manual_seed(5)
    tsk = random_tsk(gen)
    params = {k: v.detach() for k, v in tsk.named_parameters()}
    x = torch.tensor([0.4, -1.1], dtype=torch.float64)
    grads = torch.func.grad(lambda p: torch.func.functional_call(tsk, p, (x,)).squeeze())(params)
    tsk(x).squeeze().backward()
    for name, p in tsk.named_parameters():
        torch.testing.assert_close(grads[name], p.grad)


def test_widths_stay_positive_and_keep_eq_28_gradient():
    mf = GaussianMF(1, 1, centers=[[0.0]], sigmas=[[0.5]], dtype=torch.float64)
    with torch.no_grad():
        mf.sigmas.fill_(-0.5)  # an optimizer may push sigma negative: the width used is |sigma| + eps
    assert mf.widths.item() == pytest.approx(0.5)
    with torch.no_grad():
        mf.sigmas.fill_(0.5)
    x = torch.tensor([[0.7]], dtype=torch.float64)
    mf.memberships(x).sum().backward()
    mu = math.exp(-((0.7 / 0.5) ** 2))
    assert mf.sigmas.grad.item() == pytest.approx(mu * 2 * 0.7**2 / 0.5**3, rel=1e-12)  # dmu/dsigma, eq. (28)


def test_initialisation_from_ranges():
    mf = GaussianMF(2, 3, ranges=[(-1.0, 1.0), (-2.0, 2.0)], dtype=torch.float64)
    torch.testing.assert_close(mf.centers, torch.tensor([[-1.0, 0.0, 1.0], [-2.0, 0.0, 2.0]], dtype=torch.float64))
    # Neighbouring sets cross at membership 0.5, halfway between their centres.
    mu = mf.memberships(torch.tensor([[-0.5, 1.0]], dtype=torch.float64))[0]
    torch.testing.assert_close(mu[0, :2], torch.tensor([0.5, 0.5], dtype=torch.float64))
    torch.testing.assert_close(mu[1, 1:], torch.tensor([0.5, 0.5], dtype=torch.float64))
    with torch.no_grad():
        mf.centers.add_(1.0)
    mf.reset_parameters()
    assert mf.centers[0, 0].item() == -1.0


def test_explicit_values_broadcast_to_learners_and_reject_bad_shapes():
    tsk = TSK(2, 1, 3, learners=4, centers=[[-1.0, 0.0, 1.0], [-2.0, 0.0, 2.0]], sigmas=[[0.75] * 3, [1.5] * 3])
    assert tsk.antecedent.centers.shape == (4, 2, 3)
    assert (tsk.antecedent.sigmas[:, 1] == 1.5).all()
    with pytest.raises(ValueError, match="centers"):
        TSK(2, 1, 3, centers=torch.zeros(2, 4))
    with pytest.raises(ValueError, match="sigmas"):
        TSK(2, 1, 3, sigmas=-torch.ones(2, 3))
    with pytest.raises(ValueError, match="order"):
        TSK(2, 1, 3, order=2)
    with pytest.raises(ValueError, match="learners"):
        TSK(2, 1, 3, learners=0)
    with pytest.raises(ValueError, match="in_features=2"):
        TSK(2, 1, 3)(torch.zeros(5, 3))
    with pytest.raises(ValueError, match="learners=4"):
        tsk(torch.zeros(3, 2))


def test_first_order_consequents():
    # One input, two sets; rule outputs a*x + b. At x = 0 both rules fire equally.
    tsk = TSK(1, 1, 2, order=1, centers=[[-1.0, 1.0]], sigmas=[[1.0, 1.0]],
              consequents=[[[2.0, 1.0]], [[-1.0, 3.0]]], dtype=torch.float64)
    assert tsk(torch.tensor([[0.0]], dtype=torch.float64)).item() == pytest.approx(2.0)
    x = 0.5
    w = np.array([math.exp(-((x + 1) ** 2)), math.exp(-((x - 1) ** 2))])
    expected = (w / w.sum()) @ np.array([2 * x + 1, -x + 3])
    assert tsk(torch.tensor([[x]], dtype=torch.float64)).item() == pytest.approx(expected, rel=1e-12)


def test_several_outputs():
    tsk = TSK(2, 3, 2, consequents=torch.arange(12.0).view(4, 3))
    y, firing = tsk(torch.zeros(5, 2), return_firing=True)
    assert y.shape == (5, 3) and firing.shape == (5, 4)
    torch.testing.assert_close(firing.sum(-1), torch.ones(5))
    torch.testing.assert_close(y[0], firing[0] @ torch.arange(12.0).view(4, 3))


def test_rule_table_is_a_buffer_that_follows_the_module():
    rules = GridRuleBase(2, 3)
    assert "rule_index" in dict(rules.named_buffers())
    assert rules.rule_index.tolist()[:4] == [[0, 0], [0, 1], [0, 2], [1, 0]]
    tsk = TSK(2, 1, 3).to(torch.float64)
    assert tsk.rules.rule_index.dtype == torch.long and tsk.consequents.dtype == torch.float64
    assert set(tsk.state_dict()) == {"antecedent.centers", "antecedent.sigmas", "consequents",
                                     "rules.rule_index", "rules.input_index"}


def test_decision_table_in_the_papers_layout():
    table_i = paper.DECISION_TABLES[1, "pursuer"][1]
    cells = [[f"{v:.4f}" for v in row] for row in table_i]  # the paper prints four decimals
    tsk = TSK(2, 1, 3, consequents=torch.tensor(table_i).view(9, 1), input_names=["delta_p", "delta_p_dot"],
              output_names=["u_p"])
    table = tsk.decision_table()
    lines = str(table).splitlines()
    assert lines[0].split() == ["delta_p", "\\", "delta_p_dot", "N", "Z", "P"]
    assert [line.split() for line in lines[1:4]] == [[name, *row] for name, row in zip("NZP", cells, strict=True)]
    assert cells[0][1] == "-0.2595" and cells[1][1] == "0.0600"  # signs and trailing zeros as the paper prints them
    assert table.rules()[1] == f"IF delta_p is N AND delta_p_dot is Z THEN u_p = {cells[0][1]}"
    assert f"| N | {' | '.join(cells[0])} |" in table.to_markdown()
    assert table.values[2, 1].item() == pytest.approx(table_i[2][1])
    assert GaussianMF(1, 5).n_mfs == 5
    assert TSK(1, 1, 5).decision_table().mf_labels[0] == ["NB", "NS", "Z", "PS", "PB"]


def test_print_is_informative():
    text = str(TSK(2, 1, 3, learners=8, input_names=["delta", "delta_dot"]))
    for fragment in ["in_features=2", "n_mfs=3", "rules=9", "order=0", "learners=8", "delta_dot"]:
        assert fragment in text


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_matches_cpu():
    gen = torch.Generator().manual_seed(6)
    tsk = random_tsk(gen, learners=3)
    x = torch.randn(3, 4, 2, generator=gen, dtype=torch.float64)
    torch.testing.assert_close(tsk.cuda()(x.cuda()).cpu(), tsk.cpu()(x))


def test_the_plotted_memberships_and_normalised_firing_are_the_layers():
    """The membership figure draws eq. (10) as the layer computes it; GridRuleBase.normalized is eq. (12) of
    functional."""
    from fuzzytorch.plotting import membership_curves

    tsk = TSK(2, 1, 3, learners=2, ranges=[(-1.0, 1.0), (-2.0, 2.0)], center_jitter=0.3,
              generator=torch.Generator().manual_seed(0)).double()
    curves = membership_curves(tsk, learner=1, points=50)
    assert len(curves) == 2
    for i, (x, mu) in enumerate(curves):
        inputs = torch.zeros(2, len(x), 2, dtype=torch.float64)
        inputs[..., i] = x
        torch.testing.assert_close(mu, tsk.antecedent.memberships(inputs)[1, :, i], rtol=1e-12, atol=1e-15)
    log_mu = tsk.antecedent(torch.randn(2, 5, 2, dtype=torch.float64))
    torch.testing.assert_close(tsk.rules.normalized(log_mu), F.normalized_firing(tsk.rules(log_mu)), rtol=0, atol=0)
