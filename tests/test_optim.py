"""TDLambda: eligibility traces (eq. (6)) and updates (eqs. (7), (30), (31)) against hand-computed numbers."""

import copy

import pytest
import torch

from fuzzytorch.optim import TDLambda


def linear_step(opt, phi, x, td, **kwargs):
    opt.zero_grad()
    (phi * torch.tensor(x, dtype=phi.dtype)).sum().backward()  # f = phi . x, so df/dphi = x
    opt.step(td, **kwargs)


def test_three_hand_computed_steps():
    phi = torch.zeros(2, dtype=torch.float64, requires_grad=True)
    opt = TDLambda([phi], lr=0.1, gamma=0.5, lam=0.5)  # trace decay gamma * lam = 0.25
    linear_step(opt, phi, [1.0, 2.0], 1.0)
    # e = [1, 2]; phi = 0.1 * 1 * e
    torch.testing.assert_close(opt.eligibility(phi), torch.tensor([1.0, 2.0], dtype=torch.float64))
    torch.testing.assert_close(phi.detach(), torch.tensor([0.1, 0.2], dtype=torch.float64))
    linear_step(opt, phi, [0.0, 1.0], -2.0)
    # e = 0.25 [1, 2] + [0, 1] = [0.25, 1.5]; phi += 0.1 * -2 * e = [-0.05, -0.3]
    torch.testing.assert_close(opt.eligibility(phi), torch.tensor([0.25, 1.5], dtype=torch.float64))
    torch.testing.assert_close(phi.detach(), torch.tensor([0.05, -0.1], dtype=torch.float64))
    opt.param_groups[0]["lr"] = 0.2  # a schedule such as eq. (38) changes lr between steps
    linear_step(opt, phi, [2.0, -1.0], 0.5)
    # e = 0.25 [0.25, 1.5] + [2, -1] = [2.0625, -0.625]; phi += 0.2 * 0.5 * e = [0.20625, -0.0625]
    torch.testing.assert_close(opt.eligibility(phi), torch.tensor([2.0625, -0.625], dtype=torch.float64))
    torch.testing.assert_close(phi.detach(), torch.tensor([0.25625, -0.1625], dtype=torch.float64))


def test_lambda_zero_is_the_plain_update_of_eq_31():
    phi = torch.tensor([1.0, -1.0], dtype=torch.float64, requires_grad=True)
    opt = TDLambda([phi], lr=0.01, gamma=0.95, lam=0.0)
    for x, signal in [([1.0, 2.0], 3.0), ([4.0, -1.0], -0.5)]:
        before = phi.detach().clone()
        linear_step(opt, phi, x, signal)
        torch.testing.assert_close(phi.detach(), before + 0.01 * signal * torch.tensor(x, dtype=torch.float64))


def test_per_learner_td_error_and_lr_broadcast_over_the_learner_dim():
    phi = torch.zeros(3, 2, dtype=torch.float64, requires_grad=True)  # 3 learners
    opt = TDLambda([phi], lr=torch.tensor([0.1, 0.2, 0.3], dtype=torch.float64), gamma=1.0, lam=1.0)
    linear_step(opt, phi, [[1.0, 1.0], [1.0, 2.0], [0.0, 1.0]], torch.tensor([1.0, -1.0, 2.0]))
    expected = torch.tensor([[0.1, 0.1], [-0.2, -0.4], [0.0, 0.6]], dtype=torch.float64)
    torch.testing.assert_close(phi.detach(), expected)
    with pytest.raises(ValueError, match="td_error"):
        linear_step(opt, phi, [[1.0, 1.0]] * 3, torch.ones(4))


def test_masked_reset_clears_only_the_masked_learners():
    phi = torch.zeros(3, 2, requires_grad=True)
    opt = TDLambda([phi], lr=0.1, gamma=0.9, lam=0.9)
    linear_step(opt, phi, [[1.0, 2.0]] * 3, 1.0)
    opt.reset_traces(torch.tensor([False, True, False]))
    torch.testing.assert_close(opt.eligibility(phi), torch.tensor([[1.0, 2.0], [0.0, 0.0], [1.0, 2.0]]))
    opt.reset_traces()
    assert (opt.eligibility(phi) == 0).all()


def test_inactive_learners_keep_traces_and_parameters():
    phi = torch.zeros(2, 2, requires_grad=True)
    opt = TDLambda([phi], lr=0.1, gamma=1.0, lam=1.0)
    linear_step(opt, phi, [[1.0, 1.0], [1.0, 1.0]], 1.0)
    linear_step(opt, phi, [[1.0, 1.0], [float("nan"), 1.0]], 1.0, active=torch.tensor([True, False]))
    torch.testing.assert_close(phi.detach(), torch.tensor([[0.3, 0.3], [0.1, 0.1]]))
    torch.testing.assert_close(opt.eligibility(phi), torch.tensor([[2.0, 2.0], [1.0, 1.0]]))


@pytest.mark.parametrize("shape", [(3, 4), (21, 7)])  # a small critic's parameter, Dai's hidden layer
def test_a_masked_step_is_the_equations_bit_for_bit(shape):
    """td_lambda with ``active``: the moving learners get e = decay e + g and phi + lr td e exactly (the same
    operations in the same order), the others keep both; a trace that went NaN on a frozen learner stays its own."""
    from fuzzytorch.optim import td_lambda

    g = torch.Generator().manual_seed(0)
    p, e, grad = (torch.randn(5, *shape, generator=g, dtype=torch.float64) for _ in range(3))
    e[3, 0, 0] = float("nan")
    lr, td = torch.rand(5, generator=g, dtype=torch.float64), torch.randn(5, generator=g, dtype=torch.float64)
    active = torch.tensor([True, False, True, False, True])
    params, traces = td_lambda({"w": p}, {"w": grad}, td, lr, 0.855, traces={"w": e}, active=active)
    trace = e * 0.855 + grad
    step = p + lr.view(5, 1, 1) * td.view(5, 1, 1) * trace
    keep = active.view(5, 1, 1)
    assert torch.equal(params["w"], torch.where(keep, step, p))
    assert torch.equal(traces["w"][~active].nan_to_num(), e[~active].nan_to_num())  # NaN kept where it was
    assert bool(traces["w"][3, 0, 0].isnan())
    assert torch.equal(traces["w"][active], trace[active]) and torch.equal(params["w"][~active], p[~active])


def test_state_dict_round_trip_resumes_identically():
    torch.manual_seed(0)
    a = torch.randn(2, 3, dtype=torch.float64, requires_grad=True)
    opt_a = TDLambda([a], lr=0.05, gamma=0.95, lam=0.9)
    xs = torch.randn(5, 2, 3, dtype=torch.float64)
    for x in xs[:2]:
        linear_step(opt_a, a, x.tolist(), 0.7)
    b = a.detach().clone().requires_grad_(True)
    opt_b = TDLambda([b], lr=1.0, gamma=0.5, lam=0.1)
    opt_b.load_state_dict(copy.deepcopy(opt_a.state_dict()))
    assert opt_b.param_groups[0]["lam"] == 0.9
    torch.testing.assert_close(opt_b.eligibility(b), opt_a.eligibility(a))
    for x in xs[2:]:
        linear_step(opt_a, a, x.tolist(), -0.3)
        linear_step(opt_b, b, x.tolist(), -0.3)
    torch.testing.assert_close(a, b, rtol=0, atol=0)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"lr": -0.1}, "lr"), ({"gamma": 0.0}, "gamma"), ({"gamma": 1.5}, "gamma"), ({"lam": -0.1}, "lam"),
     ({"lam": 1.1}, "lam"), ({"lr": torch.tensor([0.1, -1.0])}, "lr")],
)
def test_bad_hyper_parameters_raise_value_errors_naming_them(kwargs, name):
    with pytest.raises(ValueError, match=f"Invalid {name}"):
        TDLambda([torch.zeros(2, requires_grad=True)], **kwargs)


def test_parameters_without_gradients_are_skipped():
    used = torch.zeros(2, requires_grad=True)
    unused = torch.ones(2, requires_grad=True)
    opt = TDLambda([used, unused], lr=1.0, gamma=1.0, lam=0.5)
    linear_step(opt, used, [1.0, 1.0], 1.0)
    assert (unused == 1).all() and "eligibility" not in opt.state[unused]
