"""Sets and consequents from data (fuzzytorch.nn.init), the regularisers (fuzzytorch.nn.regularization), and
layers that pickle (the estimators hold them)."""

import math
import pickle

import numpy as np
import pytest
import torch

from fuzzytorch.nn import TSK
from fuzzytorch.nn.init import cluster_sigmas, fuzzy_cmeans, kmeans, kmeans_plusplus, lstsq_consequents, quantile_sets
from fuzzytorch.nn.membership import SHAPES
from fuzzytorch.nn.regularization import consequent_l2, drop_rule_mask, uniform_regularization


def blobs(n=240, dim=5, seed=0):
    g = torch.Generator().manual_seed(seed)
    means = torch.randn(4, dim, generator=g, dtype=torch.float64) * 3
    return means.repeat(n // 4, 1) + torch.randn(n, dim, generator=g, dtype=torch.float64)


def test_kmeans_matches_scikit_learn_from_the_same_start():
    cluster = pytest.importorskip("sklearn.cluster")
    x = blobs()
    starts = kmeans_plusplus(x, 6, learners=3, seed=5)
    ours = kmeans(x, 6, init=starts, learners=3, tol=0.0)
    for k in range(3):
        theirs = cluster.KMeans(6, init=starts[k].numpy(), n_init=1, algorithm="lloyd", tol=0.0).fit(x.numpy())
        assert ours.inertia[k].item() == pytest.approx(theirs.inertia_, rel=1e-10)
        assert np.allclose(np.sort(ours.centers[k].numpy(), 0), np.sort(theirs.cluster_centers_, 0), atol=1e-10)
        assert (ours.memberships[k].argmax(-1).numpy() == theirs.labels_).all()


def test_each_learner_is_the_run_with_its_own_seed():
    x = blobs()
    batch = kmeans(x, 5, learners=4, seed=10)
    assert batch.centers.shape == (4, 5, 5) and batch.memberships.shape == (4, 240, 5)
    for k in range(4):
        alone = kmeans(x, 5, seed=10 + k)
        assert torch.allclose(alone.centers, batch.centers[k], atol=1e-12)
    assert not torch.allclose(kmeans_plusplus(x, 5, seed=0), kmeans_plusplus(x, 5, seed=1))
    assert torch.equal(kmeans_plusplus(x, 5, seed=3), kmeans_plusplus(x, 5, seed=3))  # deterministic


def test_kmeans_on_well_separated_blobs_finds_them_and_is_on_the_data_dtype():
    x = blobs().float()
    result = kmeans(x, 4, seed=0)
    assert result.centers.dtype == torch.float32
    labels = result.memberships.argmax(-1)
    truth = torch.arange(240) % 4
    pairs = set(zip(truth.tolist(), labels.tolist(), strict=True))
    assert len(pairs) == 4  # every blob one cluster, every cluster one blob


def test_fuzzy_cmeans_memberships_sum_to_one_and_stay_finite_on_a_centre():
    x = blobs()
    result = fuzzy_cmeans(x, 4, learners=2, seed=0)
    assert torch.allclose(result.memberships.sum(-1), torch.ones(2, 240, dtype=torch.float64), atol=1e-12)
    assert (result.memberships >= 0).all()
    # a point exactly on a centre: membership one there, no 0/0
    on_centre = fuzzy_cmeans(x, 4, init=x[:4], max_iter=1)
    assert torch.isfinite(on_centre.memberships).all()
    with pytest.raises(ValueError, match="fuzzifier must be > 1"):
        fuzzy_cmeans(x, 4, fuzzifier=1.0)


def test_fuzzy_cmeans_tends_to_kmeans_as_the_fuzzifier_tends_to_one():
    x = blobs()
    hard = kmeans(x, 4, seed=0)
    soft = fuzzy_cmeans(x, 4, seed=0, fuzzifier=1.05)
    assert torch.allclose(torch.sort(soft.centers, 0).values, torch.sort(hard.centers, 0).values, atol=1e-3)


def test_cluster_sigmas_are_sqrt2_times_each_clusters_std_with_a_floor():
    x = torch.tensor([[0.0, 5.0], [2.0, 5.0], [10.0, 5.0]], dtype=torch.float64)
    centers = torch.tensor([[1.0, 5.0], [10.0, 5.0]], dtype=torch.float64)
    memberships = torch.tensor([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]], dtype=torch.float64)
    sigmas = cluster_sigmas(x, centers, memberships, min_sigma=0.1)
    std0 = x[:, 0].std(correction=0).item()
    assert sigmas[0, 0].item() == pytest.approx(math.sqrt(2) * 1.0)  # the first cluster's std on x1 is 1
    assert sigmas[1, 0].item() == pytest.approx(0.1 * std0)  # a single point: the floor
    assert sigmas[0, 1].item() == pytest.approx(torch.finfo(torch.float64).eps)  # a constant input: eps, not zero
    with pytest.raises(ValueError, match="scale must be > 0"):
        cluster_sigmas(x, centers, memberships, scale=0.0)


def test_quantile_sets_cross_at_one_half_and_take_per_input_counts():
    x = torch.stack([torch.arange(101.0), torch.arange(101.0) ** 2], -1)
    centers, sigmas = quantile_sets(x, 3)
    assert torch.allclose(centers[0], torch.tensor([0.0, 50.0, 100.0]))
    mu_midpoint = torch.exp(-((25.0 - centers[0, 0]) / sigmas[0, 0]) ** 2)  # halfway between the first two
    assert mu_midpoint.item() == pytest.approx(0.5)
    per_input_centers, per_input_sigmas = quantile_sets(x, [1, 4])
    assert [s.shape[0] for s in per_input_sigmas] == [1, 4]
    assert [c.shape[0] for c in per_input_centers] == [1, 4]
    assert per_input_centers[0].item() == 50.0
    with pytest.raises(ValueError, match="n_mfs must be an integer >= 1 or 2 such integers"):
        quantile_sets(x, [2, 0])


def test_lstsq_consequents_solve_the_ridge_problem_of_torch_linalg_lstsq():
    g = torch.Generator().manual_seed(0)
    x = torch.randn(30, 3, generator=g, dtype=torch.float64)
    firing = torch.softmax(torch.randn(30, 4, generator=g, dtype=torch.float64), -1)
    y = torch.randn(30, 2, generator=g, dtype=torch.float64)
    ridge = 0.3
    theta = lstsq_consequents(firing, y, x, order=1, ridge=ridge)
    assert theta.shape == (4, 2, 4)
    z = torch.cat([x, torch.ones(30, 1, dtype=torch.float64)], -1)
    phi = (firing.unsqueeze(-1) * z.unsqueeze(-2)).flatten(-2)
    augmented = torch.cat([phi, math.sqrt(ridge) * torch.eye(16, dtype=torch.float64)])
    expected = torch.linalg.lstsq(augmented, torch.cat([y, torch.zeros(16, 2, dtype=torch.float64)])).solution
    assert torch.allclose(theta, expected.reshape(4, 4, 2).transpose(-1, -2), atol=1e-10)
    theta0 = lstsq_consequents(firing, y, order=0, ridge=ridge)
    expected0 = torch.linalg.lstsq(torch.cat([firing, math.sqrt(ridge) * torch.eye(4, dtype=torch.float64)]),
                                   torch.cat([y, torch.zeros(4, 2, dtype=torch.float64)])).solution
    assert torch.allclose(theta0, expected0, atol=1e-10)


def test_lstsq_consequents_recover_a_linear_target_and_never_give_nan():
    g = torch.Generator().manual_seed(1)
    x = torch.randn(3, 50, 2, generator=g)  # three learners, each its own data
    firing = torch.softmax(torch.randn(3, 50, 6, generator=g), -1)
    y = x @ torch.tensor([[1.5], [-0.5]]) + 2.0
    theta = lstsq_consequents(firing, y, x, ridge=1e-9)
    fitted = (firing.unsqueeze(-1) * (theta.unsqueeze(1) * torch.cat([x, torch.ones_like(x[..., :1])], -1)
                                      .unsqueeze(-2).unsqueeze(-2)).sum(-1)).sum(-2)
    assert torch.allclose(fitted, y, atol=1e-4)
    # rules that never fire, duplicated rules and fewer samples than unknowns: finite, no NaN
    dead = torch.zeros(5, 8)
    dead[:, :2] = 0.5
    assert torch.isfinite(lstsq_consequents(dead, torch.randn(5, 1), torch.randn(5, 40), ridge=1e-3)).all()
    with pytest.raises(ValueError, match="ridge must be > 0"):
        lstsq_consequents(firing, y, x, ridge=0.0)


def test_drop_rule_mask_keeps_one_minus_p_and_always_one_rule():
    g = torch.Generator().manual_seed(0)
    mask = drop_rule_mask((3, 2000, 8), torch.tensor([0.0, 0.5, 0.9]).view(3, 1, 1), generator=g)
    assert mask.dtype == torch.bool
    assert mask[0].all()
    assert mask[1].float().mean().item() == pytest.approx(0.5, abs=0.01)
    assert mask.any(-1).all()  # p = 0.9 of 8 rules leaves a row empty 43 % of the time; one rule is put back
    assert mask[2].float().mean().item() == pytest.approx(0.1 + 0.9**8 / 8, abs=0.01)
    with pytest.raises(ValueError, match=r"p \(the DropRule probability\) must be in \[0, 1\)"):
        drop_rule_mask((2, 3), 1.0)


def test_uniform_regularization_is_zero_for_equal_shares_and_pushes_towards_them():
    equal = torch.full((2, 10, 4), 0.25)
    assert torch.equal(uniform_regularization(equal), torch.zeros(2))
    logits = torch.tensor([[2.0, 0.0, 0.0, -1.0]]).repeat(10, 1).requires_grad_()
    firing = torch.softmax(logits, -1)
    penalty = uniform_regularization(firing)
    expected = ((firing.mean(0) - 0.25) ** 2).sum()
    assert penalty.item() == pytest.approx(expected.item())
    penalty.backward()
    assert logits.grad[0, 0] > 0 and logits.grad[0, 3] < 0  # the dominant rule is pushed down, the weak one up


def test_consequent_l2_leaves_first_order_biases_out():
    first = torch.ones(2, 3, 1, 4)  # (L, R, O, N + 1)
    assert torch.equal(consequent_l2(first, 1), torch.full((2,), 9.0))
    assert torch.equal(consequent_l2(first, 1, include_bias=True), torch.full((2,), 12.0))
    assert torch.equal(consequent_l2(torch.ones(2, 3, 2), 0), torch.full((2,), 6.0))


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_layers_of_every_shape_pickle(shape):
    layer = TSK(3, 2, rules="per_rule", n_rules=4, firing="htsk", order=1, membership=shape)
    copy = pickle.loads(pickle.dumps(layer))  # what scikit-learn's clone, joblib and pickled estimators need
    x = torch.randn(5, 3, generator=torch.Generator().manual_seed(0))
    assert torch.equal(copy(x), layer(x)) and copy.antecedent.shape is layer.antecedent.shape


@pytest.mark.parametrize(("call", "match"), [
    (lambda x: kmeans(x, 0), r"k must be an integer in \[1, 240\]"),
    (lambda x: kmeans(x, 3, learners=2, init=torch.zeros(3, 4)), r"init must have shape \(3, 5\)"),
    (lambda x: kmeans(x.unsqueeze(0).expand(3, -1, -1), 3, learners=2), r"x must have shape \(B, N\) or \(2, B, N\)"),
    (lambda x: kmeans(x.long(), 3), "floating-point"),
    (lambda x: kmeans(x, 3, max_iter=0), "max_iter must be an integer >= 1"),
])
def test_clear_errors(call, match):
    with pytest.raises(ValueError, match=match):
        call(blobs())
