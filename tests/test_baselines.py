"""The compared techniques of §6.3: tabular Q(λ)-learning and Dai et al.'s network critic."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from conftest import agent_act, agent_begin, agent_learn, compose, read_results, run_train_py

from fuzzytorch import paper, rng
from fuzzytorch.agents import DaiAgent, DaiConfig, QLearningAgent, QLearningConfig, make_agent
from fuzzytorch.agents.base import Transition, output_and_gradients
from fuzzytorch.agents.dai import FEATURES
from fuzzytorch.agents.qlearning import bin_index, inner_edges, trace_capacity
from fuzzytorch.training import Trainer, run, to_config

F64 = torch.float64
RESULT_KEYS = {"game", "method", "seed", "learners", "episodes", "completed_episodes", "status", "learning_time_s",
               "compile_time_s", "engine", "steps", "evaluation", "diverged"}


def obs(*rows: tuple[float, float]) -> torch.Tensor:
    """Observations ``(L, 4)`` with the given (δ, δ̇) and an arbitrary distance and heading."""
    return torch.tensor([[d, dd, 5.0, 0.3] for d, dd in rows], dtype=F64)


def transition(o, action, reward, next_o, active=None, terminated=None) -> Transition:
    action = torch.as_tensor(action, dtype=F64)
    L = action.shape[0]
    no = torch.zeros(L, dtype=torch.bool)
    return Transition(o, action, action, torch.as_tensor(reward, dtype=F64), next_o,
                      no if terminated is None else terminated, no,
                      torch.ones(L, dtype=torch.bool) if active is None else active)


def start(agent, episode: int | list[int]) -> None:
    episode = torch.as_tensor([episode] * agent.learners if isinstance(episode, int) else episode)
    agent_begin(agent, torch.ones(agent.learners, dtype=torch.bool), episode)


# ---------------------------------------------------------------------------------------------- tabular Q(λ)
def tiny_agent(**overrides) -> QLearningAgent:
    """δ in 2 bins (edge at 0), δ̇ in 1, actions (−0.5, 0, 0.5); γ = 0.5, λ = 0.3 (§6.3); α = 1/i."""
    cfg = QLearningConfig(alpha_power=1.0, delta_bins=2, delta_dot_bins=1, actions=3, **overrides)
    agent = QLearningAgent(cfg, 1, rng.learner_keys(0, 1), max_steer=0.5, episodes=10)
    start(agent, 2)  # α = 1/2
    return agent


# Three steps, s0 = (δ < 0), s1 = (δ >= 0); actions a0 = −0.5, a1 = 0, a2 = 0.5; γλ = 0.15, α = 0.5.
#   1. s0, a1, r = 0.5, -> s1: Δ = 0.5 + 0.5·0 − 0 = 0.5;   e(s0,a1) = 1;  Q(s0,a1) = 0.5·0.5 = 0.25
#   2. s1, a2, r = 1.0, -> s0: a2 ties the max (greedy): e(s0,a1) = 0.15;
#      Δ = 1 + 0.5·0.25 − 0 = 1.125;  e(s1,a2) = 1;
#      Q(s0,a1) = 0.25 + 0.5·1.125·0.15 = 0.334375;  Q(s1,a2) = 0.5·1.125 = 0.5625
#   3. s0, a0, r = −0.2, -> s1: a0 is not greedy (0 < 0.334375).  Δ = −0.2 + 0.5·0.5625 − 0 = 0.08125
#      Watkins: all traces cut to 0, e(s0,a0) = 1: Q(s0,a0) = 0.5·0.08125 = 0.040625, the rest unchanged.
#      naive:   e(s1,a2) = 0.15, e(s0,a1) = 0.0225 but replaced (s0 is visited): Q(s1,a2) += 0.5·0.08125·0.15
#      naive, accumulating traces: e(s0,a1) = 0.0225 stays: Q(s0,a1) += 0.5·0.08125·0.0225
#      Peng:    V(s0) = 0.334375, Δ' = −0.2 + 0.28125 − 0.334375 = −0.253125 moves the decayed traces:
#               Q(s0,a1) += 0.5·(−0.253125)·0.0225, Q(s1,a2) += 0.5·(−0.253125)·0.15; Q(s0,a0) += 0.5·0.08125
STEPS = [((-0.4, 0.0), 0.0, 0.5, (0.2, 0.0)), ((0.2, 0.0), 0.5, 1.0, (-0.3, 0.0)),
         ((-0.3, 0.0), -0.5, -0.2, (0.1, 0.0))]
AFTER_2 = [[0.0, 0.334375, 0.0], [0.0, 0.0, 0.5625]]
AFTER_3 = {
    ("watkins", "replacing"): ([[0.040625, 0.334375, 0.0], [0.0, 0.0, 0.5625]],
                               [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]),
    ("naive", "replacing"): ([[0.040625, 0.334375, 0.0], [0.0, 0.0, 0.5625 + 0.00609375]],
                             [[1.0, 0.0, 0.0], [0.0, 0.0, 0.15]]),
    ("naive", "accumulating"): ([[0.040625, 0.334375 + 0.000914062500, 0.0], [0.0, 0.0, 0.5625 + 0.00609375]],
                                [[1.0, 0.0225, 0.0], [0.0, 0.0, 0.15]]),
    ("peng", "replacing"): ([[0.040625, 0.334375 - 0.002847656250, 0.0], [0.0, 0.0, 0.5625 - 0.018984375]],
                            [[1.0, 0.0, 0.0], [0.0, 0.0, 0.15]]),
}


@pytest.mark.parametrize(("variant", "traces"), list(AFTER_3))
def test_q_lambda_on_a_hand_computed_three_step_example(variant, traces):
    agent = tiny_agent(variant=variant, traces=traces)
    td = []
    for i, (s, a, r, s2) in enumerate(STEPS):
        td.append(agent_learn(agent, transition(obs(s), [a], [r], obs(s2))).item())
        if i == 0:
            torch.testing.assert_close(agent.q[0, :, 0], torch.tensor([[0.0, 0.25, 0.0], [0.0] * 3], dtype=F64))
            torch.testing.assert_close(agent.eligibility[0, :, 0],
                                       torch.tensor([[0.0, 1.0, 0.0], [0.0] * 3], dtype=F64))
        if i == 1:
            torch.testing.assert_close(agent.q[0, :, 0], torch.tensor(AFTER_2, dtype=F64))
            torch.testing.assert_close(agent.eligibility[0, :, 0],
                                       torch.tensor([[0.0, 0.15, 0.0], [0.0, 0.0, 1.0]], dtype=F64))
    assert td == pytest.approx([0.5, 1.125, 0.08125], abs=1e-15)
    q, e = AFTER_3[(variant, traces)]
    torch.testing.assert_close(agent.q[0, :, 0], torch.tensor(q, dtype=F64), rtol=0, atol=1e-15)
    torch.testing.assert_close(agent.eligibility[0, :, 0], torch.tensor(e, dtype=F64), rtol=0, atol=1e-15)


def test_watkins_cuts_the_traces_after_a_non_greedy_action_and_only_then():
    agent = tiny_agent()
    agent.q[0, 1, 0] = torch.tensor([0.0, 1.0, 0.0], dtype=F64)  # in s1 the greedy action is 0
    agent_learn(agent, transition(obs((-0.4, 0.0)), [0.5], [0.1], obs((0.2, 0.0))))
    agent_learn(agent, transition(obs((0.2, 0.0)), [0.0], [0.1], obs((0.3, 0.0))))  # greedy: the trace decays
    assert agent.eligibility[0, 0, 0, 2].item() == pytest.approx(0.15)
    before = agent.q.clone()
    td = agent_learn(agent, transition(obs((0.3, 0.0)), [-0.5], [0.1], obs((0.3, 0.0)))).item()  # not greedy: cut
    assert agent.eligibility[0, :, 0].count_nonzero().item() == 1
    assert agent.eligibility[0, 1, 0, 0].item() == 1.0
    changed = (agent.q != before).nonzero().tolist()
    assert changed == [[0, 1, 0, 0]] and agent.q[0, 1, 0, 0].item() == pytest.approx(0.5 * td)


def test_episode_start_sets_alpha_and_epsilon_and_clears_the_traces_of_the_masked_learners():
    agent = QLearningAgent(QLearningConfig(), 3, rng.learner_keys(0, 3), max_steer=0.5, episodes=10)
    agent.eligibility.fill_(1.0)
    agent_begin(agent, torch.tensor([True, True, False]), torch.tensor([1, 8, 5]))
    torch.testing.assert_close(agent.alpha, torch.tensor([1.0, 8 ** -0.7, 1.0], dtype=F64))  # eq. (40)
    torch.testing.assert_close(agent.epsilon, torch.tensor([0.1, 0.1 / 8, 0.1], dtype=F64))  # eq. (41)
    assert agent.eligibility.flatten(1).sum(1).tolist() == [0.0, 0.0, agent.eligibility[2].numel()]


def test_trace_capacity_keeps_every_dropped_entry_below_eps():
    assert trace_capacity(0.15, False, F64, 525) == 19  # §6.3's γλ in float64
    assert trace_capacity(0.15, False, torch.float32, 525) == 9
    for decay, accumulating in [(0.15, False), (0.15, True), (0.9, False), (0.5, True)]:
        k = trace_capacity(decay, accumulating, F64, 10**6)
        peak = 1 / (1 - decay) if accumulating else 1.0
        assert decay ** k * peak < torch.finfo(F64).eps <= decay ** (k - 1) * peak  # the fewest that do
    assert trace_capacity(0.0, False, F64, 525) == 1 and trace_capacity(1.0, False, F64, 525) == 525
    assert trace_capacity(0.999, False, F64, 525) == 525  # the whole table: the dense trace
    assert tuple(QLearningAgent(QLearningConfig(), 2, rng.learner_keys(0, 2), 0.5, 1).eligibility.shape) == (2, 19)


@pytest.mark.parametrize(("variant", "traces"), list(AFTER_3))
def test_sparse_traces_give_the_dense_traces_numbers(variant, traces):
    # random states and actions over the whole table: nearly every tick a new cell, so entries are evicted
    gen = torch.Generator().manual_seed(0)
    agents = [QLearningAgent(QLearningConfig(variant=variant, traces=traces, trace_entries=n, epsilon=0.0), 3,
                             rng.learner_keys(0, 3), max_steer=0.5, episodes=1) for n in (0, 15 * 5 * 7)]
    assert [a.trace_entries for a in agents] == [trace_capacity(0.15, traces == "accumulating", F64, 525), 525]
    for agent in agents:
        start(agent, 1)  # α = 1
    evicted = False
    for _ in range(120):
        o = torch.cat([torch.rand(3, 1, generator=gen) * 6 - 3, torch.rand(3, 1, generator=gen) * 4 - 2,
                       torch.ones(3, 2)], 1).double()
        o2 = torch.cat([o[:, :2] + 0.3 * torch.randn(3, 2, generator=gen, dtype=F64), o[:, 2:]], 1)
        action = torch.linspace(-0.5, 0.5, 7, dtype=F64)[torch.randint(7, (3,), generator=gen)]
        reward = torch.randn(3, generator=gen, dtype=F64)
        for agent in agents:
            agent_learn(agent, transition(o, action, reward, o2))
        sparse, dense = agents
        evicted |= bool((dense.eligibility.flatten(1) > 0).sum(1).gt(sparse.trace_entries).any())
        torch.testing.assert_close(sparse.q, dense.q, rtol=1e-13, atol=torch.finfo(F64).eps)
        dense_e = torch.zeros(3, 525, dtype=F64).scatter(1, sparse.eligibility_index, sparse.eligibility)
        torch.testing.assert_close(dense_e, dense.eligibility.flatten(1), rtol=0, atol=torch.finfo(F64).eps)
    assert evicted or variant == "watkins"  # Watkins's cuts after the random actions keep the trace short
    assert sparse.q.abs().sum() > 0


def test_a_dense_trace_checkpoint_loads_as_its_largest_entries():
    dense = QLearningAgent(QLearningConfig(trace_entries=525), 2, rng.learner_keys(0, 2), 0.5, 1)
    dense.eligibility.copy_(0.15 ** torch.arange(525, dtype=F64).view(1, 15, 5, 7).expand(2, -1, -1, -1))
    old = {k: v for k, v in dense.state_dict().items() if k != "eligibility_index"}  # as written before the cells
    sparse = QLearningAgent(QLearningConfig(), 2, rng.learner_keys(0, 2), 0.5, 1)
    sparse.load_state_dict(old)
    assert sparse.eligibility_index.tolist() == [list(range(19))] * 2
    torch.testing.assert_close(sparse.eligibility, 0.15 ** torch.arange(19, dtype=F64).expand(2, -1), rtol=0, atol=0)
    again = QLearningAgent(QLearningConfig(trace_entries=525), 2, rng.learner_keys(0, 2), 0.5, 1)
    again.load_state_dict(old)
    torch.testing.assert_close(again.eligibility, dense.eligibility, rtol=0, atol=0)


def test_sparse_traces_train_as_the_dense_ones(small_overrides):
    base = ["method=qlearning", "train.episodes=2", "learners=2", "train.compile=false", "eval.every=0",
            *small_overrides, "game.max_steps=100"]
    runs = [Trainer(to_config(compose([*base, f"method.trace_entries={n}"]))) for n in (0, 525)]
    for trainer in runs:
        trainer.train()
    sparse, dense = runs
    np.testing.assert_array_equal(sparse.capture_step, dense.capture_step)
    assert sparse.total_steps() == dense.total_steps()
    torch.testing.assert_close(sparse.agents["pursuer"].q, dense.agents["pursuer"].q, rtol=1e-12, atol=1e-15)


def test_bins_follow_the_documented_edges():
    edges = inner_edges(4, math.pi, F64, "cpu")
    torch.testing.assert_close(edges, torch.tensor([-math.pi / 2, 0.0, math.pi / 2], dtype=F64))
    x = torch.tensor([-10.0, -math.pi, -math.pi / 2, -1e-12, 0.0, 1e-12, math.pi / 2, math.pi, 10.0], dtype=F64)
    # [e_k, e_k+1): a value on an edge goes to the bin above it; beyond the outer edges, the outer bins.
    assert bin_index(x, edges).tolist() == [0, 0, 1, 1, 2, 2, 3, 3, 3]
    # torch.bucketize's bins (right=True), NaN and infinities included
    g = torch.Generator().manual_seed(0)
    y = torch.cat([torch.randn(200, generator=g, dtype=F64) * 3, edges, -edges, torch.tensor([
        float("nan"), float("inf"), -float("inf"), -0.0], dtype=F64)])
    assert torch.equal(bin_index(y, edges), torch.bucketize(y, edges, right=True))

    agent = QLearningAgent(QLearningConfig(), 1, rng.learner_keys(0, 1), max_steer=0.5, episodes=1)
    assert tuple(agent.q.shape) == (1, 15, 5, 7)
    torch.testing.assert_close(agent.delta_dot_edges, torch.tensor([-1.2, -0.4, 0.4, 1.2], dtype=F64))
    torch.testing.assert_close(agent.steering, torch.linspace(-0.5, 0.5, 7, dtype=F64))
    d_edge = agent.delta_edges[7].item()  # the first edge above 0: δ = 0 sits in the middle bin, 7
    o = torch.tensor([[0.0, 0.0, 1, 0], [d_edge, 0.4, 1, 0], [-4.0, -9.0, 1, 0], [4.0, 1.2, 1, 0]], dtype=F64)
    assert agent.state_index(o).tolist() == [7 * 5 + 2, 8 * 5 + 3, 0, 14 * 5 + 4]
    u = torch.tensor([-0.5, -0.25, -0.2, 0.0, 0.49, 9.0], dtype=F64)
    assert agent.action_index(u).tolist() == [0, 2, 2, 3, 6, 6]  # the nearest action (−0.25 is a midpoint)


def test_epsilon_greedy_draws_are_a_function_of_keys_and_steps():
    keys = rng.learner_keys(3, 4)
    steps = torch.tensor([0, 17, 17, 250])
    o = obs((0.05, 0.0), (0.05, 0.0), (2.0, 1.0), (-0.7, -3.0))

    always = QLearningAgent(QLearningConfig(epsilon=1.0), 4, keys, max_steer=0.5, episodes=5)
    start(always, 1)  # ε = 1: every action is the random one, from stream EXPLORATION + 4
    expected = torch.linspace(-0.5, 0.5, 7, dtype=F64)[rng.randint(keys, rng.RANDOM_ACTION, steps, 7)]
    torch.testing.assert_close(agent_act(always, o, steps), expected)

    half = QLearningAgent(QLearningConfig(epsilon=1.0), 4, keys, max_steer=0.5, episodes=5)
    start(half, 2)  # ε = 0.5: explore where the uniform of stream EXPLORATION + 3 is below it
    explore = rng.uniform(keys, rng.EPSILON_GREEDY, steps) < 0.5
    torch.testing.assert_close(agent_act(half, o, steps), torch.where(explore, expected, torch.zeros_like(expected)))

    # learner k of a batch draws what a single learner with seed 3 + k draws; the evader's streams differ
    batch = QLearningAgent(QLearningConfig(epsilon=1.0), 4, keys, max_steer=0.5, episodes=5)
    single = QLearningAgent(QLearningConfig(epsilon=1.0), 1, rng.learner_keys(5, 1), max_steer=0.5, episodes=5)
    evader = QLearningAgent(QLearningConfig(epsilon=1.0), 4, keys, max_steer=0.5, episodes=5,
                            stream=rng.role_stream("evader"))
    for agent in (batch, single, evader):
        start(agent, 3)
    a_batch, a_single, a_evader = [], [], []
    for t in range(2000):
        a_batch.append(agent_act(batch, o, torch.full((4,), t)))
        a_single.append(agent_act(single, o[2:3], torch.full((1,), t)))
        a_evader.append(agent_act(evader, o, torch.full((4,), t)))
    a_batch, a_single, a_evader = torch.stack(a_batch), torch.stack(a_single), torch.stack(a_evader)
    torch.testing.assert_close(a_batch[:, 2], a_single[:, 0], rtol=0, atol=0)
    assert not torch.equal(a_batch, a_evader)
    assert (a_batch[:, 0] != 0).double().mean().item() == pytest.approx(1 / 3 * 6 / 7, abs=0.03)


def test_greedy_policy_on_evaluation_batches_with_ties_going_straight():
    agent = QLearningAgent(QLearningConfig(), 2, rng.learner_keys(0, 2), max_steer=0.5, episodes=1)
    row = agent.state_index(obs((0.3, 0.0)))[0].item()
    i, j = divmod(row, 5)
    agent.q[0, i, j, 6] = 1.0  # learner 0 has learned to turn fully left at δ = 0.3
    snapshot = agent.controller()
    assert set(snapshot) == {"q"}
    agent.q.zero_()
    o = obs((0.3, 0.0), (-2.0, 0.0), (0.3, 0.0)).expand(2, 3, 4)  # (L, S, 4)
    assert agent.policy()(o).tolist() == [[0.0] * 3] * 2
    assert agent.policy(snapshot)(o).tolist() == [[0.5, 0.0, 0.5], [0.0, 0.0, 0.0]]
    agent.load_state(snapshot, torch.tensor([False, True]))
    assert agent.q.abs().sum().item() == 0.0  # learner 1's table was all zeros anyway
    agent.load_state(snapshot, torch.tensor([True, False]))
    assert agent.policy()(o[:, :1]).tolist() == [[0.5], [0.0]]


def test_inactive_and_non_finite_learners_are_not_updated():
    agent = QLearningAgent(QLearningConfig(), 3, rng.learner_keys(0, 3), max_steer=0.5, episodes=1)
    start(agent, 1)
    o = obs((0.1, 0.0), (0.1, 0.0), (0.1, 0.0))
    td = agent_learn(agent, transition(o, [0.0] * 3, [0.3, float("nan"), 0.3], o,
                                active=torch.tensor([True, True, False])))
    assert td[0].item() == pytest.approx(0.3) and math.isnan(td[1].item())
    assert agent.q.flatten(1).abs().sum(1).tolist() == pytest.approx([0.3, 0.0, 0.0])
    assert agent.nonfinite()["q"].tolist() == [False, False, False]
    agent.q[2, 0, 0, 0] = float("inf")
    assert agent.nonfinite()["q"].tolist() == [False, False, True]


def test_tabular_learner_k_of_a_batch_is_the_single_run_with_seed_plus_k(small_overrides):
    base = ["method=qlearning", "train.episodes=4", *small_overrides]
    batch = Trainer(to_config(compose([*base, "learners=3", "seed=5"])))
    batch.train()
    single = Trainer(to_config(compose([*base, "learners=1", "seed=7"])))
    single.train()
    np.testing.assert_array_equal(batch.capture_step[2], single.capture_step[0])
    torch.testing.assert_close(batch.agents["pursuer"].q[2], single.agents["pursuer"].q[0], rtol=0, atol=0)
    assert batch.agents["pursuer"].q[2].abs().sum() > 0
    state = batch.agents["pursuer"].state_dict()
    fresh = make_agent(to_config(compose(base)).method, learners=3, keys=rng.learner_keys(5, 3), max_steer=0.5,
                       episodes=4)
    fresh.load_state_dict(state)
    torch.testing.assert_close(fresh.q, batch.agents["pursuer"].q, rtol=0, atol=0)


def test_a_paused_tabular_run_resumes_exactly(tmp_path, small_overrides):
    base = ["method=qlearning", "train.episodes=6", "learners=2", "eval.every=2", *small_overrides]
    straight = run(compose(base), tmp_path / "straight")
    run(compose([*base, "train.stop_after=3"]), tmp_path / "first")
    resumed = run(compose([*base, f"resume={tmp_path / 'first' / 'last.pt'}"]), tmp_path / "second")
    for r in (straight, resumed):
        r.pop("learning_time_s")
    assert resumed == straight
    a = torch.load(tmp_path / "straight" / "last.pt", weights_only=True)["trainer"]["agents"]["pursuer"]
    b = torch.load(tmp_path / "second" / "last.pt", weights_only=True)["trainer"]["agents"]["pursuer"]
    assert set(a) == {"q", "eligibility", "eligibility_index", "alpha", "epsilon", "keys"}
    for name in ("q", "eligibility", "eligibility_index", "alpha", "epsilon", "keys"):
        torch.testing.assert_close(a[name], b[name], rtol=0, atol=0)


# ---------------------------------------------------------------------------------------------- Dai et al.
def dai_agent(learners: int, seed: int = 0, **overrides) -> DaiAgent:
    return DaiAgent(DaiConfig(**overrides), learners, rng.learner_keys(seed, learners), max_steer=0.5,
                    episodes=100)


def test_dai_critic_is_a_batched_7_21_1_network_and_learner_k_is_the_single_network():
    batch, single = dai_agent(3, seed=4), dai_agent(1, seed=5)
    net = batch.critic
    assert len(FEATURES) == 7
    assert [tuple(p.shape) for p in net.parameters()] == [(3, 21, 7), (3, 21), (3, 21), (3, 1)]
    assert "7-21-1" in repr(net)
    # initial weights: 0.1 · N(0, 1) from the learner's key, stream EXPLORATION + 10, counter = flat index
    keys = rng.learner_keys(4, 3)
    torch.testing.assert_close(net.hidden_weight[:, 0, 3], 0.1 * rng.normal(keys, 11, torch.full((3,), 3)))
    torch.testing.assert_close(net.output_weight[:, 2], 0.1 * rng.normal(keys, 11, torch.full((3,), 147 + 2)))
    assert net.hidden_bias.abs().sum() == 0 and net.output_bias.abs().sum() == 0
    for p, q in zip(net.parameters(), single.critic.parameters(), strict=True):
        torch.testing.assert_close(p[1:2], q, rtol=0, atol=0)

    o = torch.randn(3, 5, 4, dtype=F64, generator=torch.Generator().manual_seed(0))
    u = torch.randn(3, 5, dtype=F64, generator=torch.Generator().manual_seed(1)) * 0.3
    q = batch.q(batch.state(), o, u)
    assert q.shape == (3, 5)
    torch.testing.assert_close(q[1:2], single.q(single.state(), o[1:2], u[1:2]), rtol=0, atol=0)
    x = batch.features(o, u)
    d, dd, uu = o[..., 0] / math.pi, o[..., 1] / 2.0, u / 0.5
    torch.testing.assert_close(x, torch.stack([d, dd, uu, o[..., 0].sin(), o[..., 0].cos(), d * uu, dd * uu], -1))
    h = torch.sigmoid(torch.einsum("lhf,lsf->lsh", net.hidden_weight, x) + net.hidden_bias[:, None])
    torch.testing.assert_close(q, (h * net.output_weight[:, None]).sum(-1) + net.output_bias)
    assert batch.actor.consequents.abs().sum() == 0  # QLFIS's actor, K = 0


@pytest.mark.parametrize("activation", ["sigmoid", "tanh"])
def test_dai_closed_form_gradients_are_autograds(activation):
    net = dai_agent(3, seed=1, activation=activation, init_std=0.7).critic
    x = torch.randn(3, 7, dtype=F64, generator=torch.Generator().manual_seed(2))
    q, grads = net.output_and_gradients(x)
    q_auto, grads_auto = output_and_gradients(net, dict(net.named_parameters()), x)  # torch.func.grad
    torch.testing.assert_close(q, q_auto, rtol=1e-14, atol=1e-15)
    assert grads.keys() == grads_auto.keys()
    for name, g in grads.items():
        torch.testing.assert_close(g, grads_auto[name], rtol=1e-13, atol=1e-15)


def test_dai_td_lambda_moves_each_learners_weights_by_its_own_td_error():
    agent = dai_agent(3, seed=2)
    start(agent, 1)
    eta = 0.1 - 0.09 * 1 / 100  # eq. (38), episode 1 of 100
    o, o2 = obs((0.4, 1.0), (-1.0, 0.0), (0.2, -2.0)), obs((0.3, 0.5), (-0.8, 0.2), (0.1, -1.0))
    a = torch.tensor([0.1, -0.3, 0.2], dtype=F64)
    before = [p.detach().clone() for p in agent.critic.parameters()]
    q = agent.critic(agent.features(o, a))  # autograd through the module itself (the agent uses torch.func)
    grads = torch.autograd.grad(q.sum(), list(agent.critic.parameters()))
    with torch.no_grad():
        state = agent.state()
        next_q = agent.q(state, o2, agent.u(state, o2))
        target = torch.tensor([0.5, -0.2, 0.1], dtype=F64) + paper.QLFIS["gamma"] * next_q
    active = torch.tensor([True, True, False])
    td = agent_learn(agent, transition(o, a, [0.5, -0.2, 0.1], o2, active=active))
    torch.testing.assert_close(td, (target - q).detach())
    assert len(set(td.tolist())) == 3
    traces = dict(agent.critic_trace.named_buffers())
    for (name, p), p0, g in zip(agent.critic.named_parameters(), before, grads, strict=True):
        scale = (eta * td * active).view(-1, *[1] * (p.dim() - 1))
        torch.testing.assert_close(p.detach(), p0 + scale * g)  # eqs. (6), (30): e_1 = ∂Q/∂φ
        torch.testing.assert_close(traces[name][:2], g[:2])
        assert traces[name][2].abs().sum() == 0
    assert agent.actor.consequents[:2].abs().sum() > 0 and agent.actor.consequents[2].abs().sum() == 0


def test_dai_exploration_is_0_1_over_the_episode():
    agent = dai_agent(3)
    agent_begin(agent, torch.tensor([True, True, False]), torch.tensor([1, 4, 10]))
    torch.testing.assert_close(agent.noise_std, torch.tensor([0.1, 0.025, 0.1], dtype=F64))
    agent_begin(agent, torch.tensor([False, False, True]), torch.tensor([1, 4, 10]))
    torch.testing.assert_close(agent.noise_std, torch.tensor([0.1, 0.025, 0.01], dtype=F64))
    steps = torch.tensor([3, 3, 3])
    noise = agent_act(agent, obs((0, 0), (0, 0), (0, 0)), steps)  # the actor says 0: the action is the noise
    expected = agent.noise_std * rng.normal(rng.learner_keys(0, 3), rng.EXPLORATION, steps)
    torch.testing.assert_close(noise, expected)


# ---------------------------------------------------------------------------------------------- end to end
@pytest.mark.parametrize("method", ["qlearning", pytest.param("dai", marks=pytest.mark.slow)])
def test_train_py_trains_the_baseline_and_writes_results(tmp_path, method, small_overrides):
    out = tmp_path / "run"
    proc = run_train_py([f"method={method}", "train.episodes=3", "learners=2", *small_overrides,
                         f"hydra.run.dir={out}"], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = read_results(out)
    assert set(results) == RESULT_KEYS
    assert (results["game"], results["method"], results["seed"], results["learners"], results["episodes"]) == (
        "case1", method, 0, 2, 3)
    assert (results["status"], results["completed_episodes"]) == ("finished", 3)
    assert results["steps"] > 0 and results["learning_time_s"] > 0 and results["diverged"] == []
    learned = [r for r in results["evaluation"] if r["pursuer"] == "learned"]
    assert len(learned) == 8 and {r["controller"] for r in learned} == {"final", "best"}
    assert all(len(r["capture_time_s"]) == 2 for r in learned)
    assert all(v is None or v > 0 for r in learned for v in r["capture_time_s"])


BAD = [
    ("method=qlearning", "method.alpha_power=-1", "method.alpha_power must be in [0, inf], got -1.0"),
    ("method=qlearning", "method.epsilon=1.5", "method.epsilon must be in [0, 1], got 1.5"),
    ("method=qlearning", "method.gamma=0", "method.gamma must be in (0, 1], got 0.0"),
    ("method=qlearning", "method.variant=sarsa", "method.variant must be one of"),
    ("method=qlearning", "method.traces=dutch", "method.traces must be one of"),
    ("method=qlearning", "method.actions=1", "method.actions must be in [2, 10000], got 1"),
    ("method=qlearning", "method.delta_dot_limit=0", "method.delta_dot_limit must be in (0, inf], got 0.0"),
    ("method=dai", "method.hidden_units=0", "method.hidden_units must be in [1, 10000], got 0"),
    ("method=dai", "method.activation=relu", "method.activation must be one of"),
    ("method=dai", "method.lam=1.5", "method.lam must be in [0, 1], got 1.5"),
    ("method=dai", "method.exploration_std=0", "method.exploration_std must be in (0, inf], got 0.0"),
]


@pytest.mark.parametrize(("method", "override", "message"), BAD)
def test_bad_values_fail_naming_the_key(method, override, message):
    with pytest.raises(ValueError) as info:
        to_config(compose([method, override]))
    assert message in str(info.value)


def test_a_run_checkpointed_with_dense_traces_resumes(small_overrides):
    """A Q(λ) checkpoint written before the sparse traces (a dense trace, no cells, in the agent's state and in the
    learners' last finite states) resumes and finishes: the trainer reads both as the agent does."""
    base = ["method=qlearning", "learners=2", "train.compile=false", "eval.every=0", *small_overrides]
    first = Trainer(to_config(compose([*base, "train.episodes=1", "method.trace_entries=525"])))
    first.train()
    state = first.state_dict()
    for part in (state["agents"]["pursuer"], state["last_good"]["pursuer"]):
        part.pop("eligibility_index")
    resumed = Trainer(to_config(compose([*base, "train.episodes=3"])))
    resumed.load_state_dict(state)
    assert resumed.last_good["pursuer"]["eligibility"].shape == (2, 19)
    resumed.train()
    assert resumed.status() == "finished" and (resumed.lengths > 0).all()


# ---------------------------------------------------------------------------------------------- compiled, in place
def test_the_packer_keeps_the_q_table_and_its_trace_apart_from_the_carry():
    """The cheap check of the test below: of Q(λ)'s state, the table and the trace's values and cells (at least
    APART values a learner) are left out of the packed carry and given back as they are."""
    from fuzzytorch.training.engine import APART, Packer

    agent = QLearningAgent(QLearningConfig(), 3, rng.learner_keys(0, 3), max_steer=0.5, episodes=10)
    state = agent.state()
    packer = Packer(state, 3, APART)
    names = list(state)  # a dict flattens in key order
    apart = [names[i] for i, spec in enumerate(packer.leaves) if spec.group < 0]
    assert apart == ["q", "eligibility", "eligibility_index"]
    packed = packer.pack(state)
    assert [t.shape for t in packed] == [(2, 3), (1, 3)]  # alpha, epsilon; keys
    back = packer.unpack(packed, packer.apart(list(state.values())))
    assert all(back[n] is state[n] for n in apart)
    assert all(torch.equal(back[n], state[n]) for n in names)


@pytest.mark.slow
def test_the_compiled_engine_with_the_q_table_apart_matches_the_eager_one(small_overrides):
    """The compiled loop does not carry the 525-cell table and its trace (copied whole every tick) but updates them
    where they lie; a compiled chunk of 24 ticks is the eager one's to rounding (the same visits, captures, cells)."""
    base = ["method=qlearning", "learners=2", "train.episodes=1", "eval.every=0", "train.chunk=24", *small_overrides]
    compiled = Trainer(to_config(compose([*base, "train.compile=true"])))
    eager = Trainer(to_config(compose([*base, "train.compile=false"])))
    for trainer in (compiled, eager):
        trainer.step()
    assert compiled.engine.compiled and not compiled.engine.retried
    apart = [spec.shape for spec in compiled.engine._packer.leaves if spec.group < 0]
    assert (16, 15, 5, 7) in apart and (16, 19) in apart  # the table, the trace's values (16 lanes)
    a, b = compiled.agents["pursuer"].state(), eager.agents["pursuer"].state()
    assert torch.equal(compiled.steps, eager.steps) and int(compiled.steps.sum()) == 48
    assert torch.equal(a["eligibility_index"], b["eligibility_index"])
    torch.testing.assert_close(a["q"], b["q"], rtol=0, atol=1e-12)
    torch.testing.assert_close(a["eligibility"], b["eligibility"], rtol=0, atol=1e-12)
    assert a["q"].abs().sum() > 0


@pytest.mark.slow
@pytest.mark.parametrize("method", ["qlearning", "dai"])
def test_learner_16_of_a_compiled_batch_of_17_is_its_single_run(method, small_overrides):
    """17 learners run on 32 lanes with the table (Q(λ)) or the network's weights and traces (Dai) updated in place;
    learner 16 is the single run of seed 16 (16 lanes), bit for bit."""
    base = [f"method={method}", "train.episodes=2", "eval.every=0", "train.compile=true", *small_overrides]
    batch = Trainer(to_config(compose([*base, "learners=17"])))
    batch.train()
    single = Trainer(to_config(compose([*base, "learners=1", "seed=16"])))
    single.train()
    assert (batch.engine.lanes, single.engine.lanes) == (32, 16)
    np.testing.assert_array_equal(batch.lengths[16], single.lengths[0])
    for name, value in single.agents["pursuer"].state().items():
        assert torch.equal(batch.agents["pursuer"].state()[name][16], value[0]), name
