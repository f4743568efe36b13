"""Fuzzy Q-learning (Jouffe 1998) on a discrete action space: its equations, its protocol, and that it learns
CartPole-v1."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

from fuzzytorch import rng
from fuzzytorch.agents import METHODS, FQLAgent, FQLConfig, Transition
from fuzzytorch.agents.fql import linear_schedule
from fuzzytorch.games.classic import CartPole, Pendulum
from fuzzytorch.games.protocol import Box

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from fql_cartpole import greedy_returns, gymnasium_starts, train_cartpole

GAME = CartPole()
OBS_SPACE, ACTION_SPACE = GAME.observation_space("agent"), GAME.action_space("agent")


def make(learners: int = 4, episodes: int = 10, seed: int = 0, **options) -> FQLAgent:
    """An agent on CartPole, with 3 sets per input (81 rules) unless told."""
    options.setdefault("n_mfs", 3)
    return FQLAgent(FQLConfig(**options), learners, rng.learner_keys(seed, learners), episodes, OBS_SPACE,
                    ACTION_SPACE)


def observations(learners: int, seed: int = 1) -> torch.Tensor:
    return GAME.observe(GAME.reset(rng.learner_keys(seed, learners), torch.zeros(learners, dtype=torch.int64)))[
        "agent"] * 20  # spread over the sets' ranges


def test_registered_with_a_schema() -> None:
    assert METHODS["fql"].schema is FQLConfig and METHODS["fql"].builder is FQLAgent


def test_rules_and_sets_come_from_the_spaces() -> None:
    """One input per observation name, n_mfs sets evenly over its range, one q-value per rule and action, all
    optimistic at 1 / (1 - gamma)."""
    agent = make(n_mfs=3)
    assert agent.fis.input_names == ["x", "x_dot", "theta", "theta_dot"]
    assert agent.fis.output_names == ["left", "right"]
    assert agent.fis.consequents.shape == (4, 81, 2)
    assert torch.allclose(agent.fis.consequents, torch.tensor(100.0, dtype=torch.float64))
    centers = agent.fis.antecedent.centers[0]
    for i, (low, high) in enumerate(OBS_SPACE.ranges()):
        assert torch.allclose(centers[i], torch.tensor([low, (low + high) / 2, high], dtype=torch.float64))
    assert make(n_mfs=5).fis.n_rules == 625
    assert make(initial_q=0.0).fis.consequents.abs().max() == 0


@pytest.mark.parametrize(("options", "message"), [
    ({"gamma": 1.0}, r"method.gamma must be in \(0, 1\)"),
    ({"lam": 1.5}, "method.lam"),
    ({"epsilon_start": -0.1}, "method.epsilon_start"),
    ({"n_mfs": 0}, "method.n_mfs"),
    ({"policy": "softmax"}, "method.policy must be one of"),
    ({"initial_q": float("nan")}, "method.initial_q"),
    ({"symmetry": "actor"}, "method.symmetry must be one of"),
])
def test_bad_options_are_refused(options: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        FQLConfig(**options)


def test_needs_a_discrete_action_space() -> None:
    pendulum = Pendulum()
    with pytest.raises(ValueError, match="Discrete action space"):
        FQLAgent(FQLConfig(), 2, rng.learner_keys(0, 2), 10, pendulum.observation_space("agent"),
                 pendulum.action_space("agent"))
    with pytest.raises(ValueError, match="max_rules"):
        make(n_mfs=9)  # 9 ** 4 = 6561 rules


def test_symmetry_ties_each_q_value_to_its_mirror_image() -> None:
    """``symmetry=q``: after learning from transitions of one side only (every observation's θ > 0), Q(x, a) =
    Q(−x, 1 − a) everywhere (to rounding of the firing), the q-values equal their mirrored pairs (rule R−1−i,
    action 1−a) bit for bit, and each update is the mean of the plain update's gradient and its mirror's: the
    plain agent's first update's change, averaged with itself mirrored."""
    plain, tied = make(learners=3), make(learners=3, symmetry="q")
    obs = observations(3).abs()  # one side of the mirror only
    next_obs = observations(3, seed=2).abs()
    t = Transition(obs, torch.tensor([0, 1, 1]), torch.tensor([0, 1, 1]), torch.ones(3, dtype=torch.float64),
                   next_obs, torch.tensor([False, True, False]), torch.zeros(3, dtype=torch.bool),
                   torch.ones(3, dtype=torch.bool))
    start = plain.begin_episode(plain.state(), torch.ones(3, dtype=torch.bool), torch.ones(3, dtype=torch.int64))
    after_plain, _ = plain.learn(start, t)
    state = tied.begin_episode(tied.state(), torch.ones(3, dtype=torch.bool), torch.ones(3, dtype=torch.int64))
    after, _ = tied.learn(state, t)
    change = after_plain["fis.consequents"] - start["fis.consequents"]
    torch.testing.assert_close(after["fis.consequents"] - state["fis.consequents"],
                               0.5 * (change + change.flip(1, 2)), rtol=1e-12, atol=1e-12)
    for _ in range(20):
        after, _ = tied.learn(after, t)
    q = after["fis.consequents"]
    assert torch.equal(q, q.flip(1, 2)) and not torch.equal(q, torch.full_like(q, 100.0))
    x = observations(3, seed=5).unsqueeze(1)
    torch.testing.assert_close(tied.q_values(after, tied.firing(after, x)),
                               tied.q_values(after, tied.firing(after, -x)).flip(-1), rtol=1e-12, atol=1e-10)
    clear = tied.q_values(after, tied.firing(after, x)).diff(dim=-1).squeeze(-1).abs() > 1e-9  # no near tie
    assert bool(clear.any()) and torch.equal(tied.greedy(after, x)[clear], 1 - tied.greedy(after, -x)[clear])


def test_symmetry_needs_sets_symmetric_about_zero() -> None:
    lopsided = Box(("x", "y"), (-1.0, 0.0), (1.0, 2.0))
    with pytest.raises(ValueError, match=r"method\.symmetry=q needs every input's sets symmetric about 0"):
        FQLAgent(FQLConfig(symmetry="q", n_mfs=3), 2, rng.learner_keys(0, 2), 10, lopsided, ACTION_SPACE)
    FQLAgent(FQLConfig(symmetry="q", n_mfs=3), 2, rng.learner_keys(0, 2), 10, Box(("x", "y"), (-1.0, -2.0),
                                                                                   (1.0, 2.0)), ACTION_SPACE)


def _q_table(learners: int, seed: int = 3) -> torch.Tensor:
    return torch.randn(learners, 81, 2, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)


@pytest.mark.parametrize("policy", ["vote", "q"])
def test_greedy_action(policy: str) -> None:
    """vote: the action with the largest firing-weighted vote of the rules' best actions; q: argmax_a Q(x, a)."""
    agent = make(6, policy=policy)
    state = {**agent.state(), "fis.consequents": _q_table(6)}
    obs = observations(6)
    firing = agent.fis.firing_strengths(obs)  # the layer's own (with the same, untouched sets)
    q = state["fis.consequents"]
    if policy == "vote":
        votes = torch.stack([(firing * (q.argmax(-1) == j)).sum(-1) for j in range(2)], dim=-1)
    else:
        votes = torch.stack([(firing * q[..., j]).sum(-1) for j in range(2)], dim=-1)
    expected = votes.argmax(-1)
    assert len(set(expected.tolist())) == 2  # the check covers both actions
    assert torch.equal(agent.greedy(state, obs), expected)
    # with ε = 0, acting is greedy; act and greedy return int64 (L,)
    action = agent.act({**state, "epsilon": torch.zeros(6, dtype=torch.float64)}, obs, torch.arange(6))
    assert action.dtype == torch.int64 and torch.equal(action, expected)
    # (L, *, n_obs) observations
    assert torch.equal(agent.greedy(state, obs.unsqueeze(1).expand(6, 3, 4)), expected.unsqueeze(1).expand(6, 3))


@pytest.mark.parametrize("policy", ["vote", "q"])
def test_exploration_is_keyed_and_batch_invariant(policy: str) -> None:
    """ε = 1 acts at random (both actions about equally often over many ticks); the draws are a pure function
    of the learner's key and step: learner k acts alone as it does in the batch."""
    agent = make(8, policy=policy)
    state = {**agent.state(), "fis.consequents": _q_table(8), "epsilon": torch.ones(8, dtype=torch.float64)}
    obs = observations(8)
    actions = torch.stack([agent.act(state, obs, torch.full((8,), t)) for t in range(200)])
    assert 0.4 < actions.double().mean() < 0.6
    again = agent.act(state, obs, torch.full((8,), 7))
    assert torch.equal(again, actions[7])
    alone = FQLAgent(FQLConfig(policy=policy, n_mfs=3), 1, rng.learner_keys(5, 1), 10, OBS_SPACE, ACTION_SPACE)
    one = {k: v[5:6] for k, v in state.items()}
    assert torch.equal(alone.act(one, obs[5:6], torch.tensor([7])), actions[7, 5:6])


@pytest.mark.parametrize("policy", ["vote", "q"])
def test_learn_is_the_td_lambda_update(policy: str) -> None:
    """Δ = r + γ V(x') − Q(x, a), with V(x') = 0 only where the game terminated (a truncation bootstraps);
    e ← γλ e + φ(x) at [., a]; q ← q + α Δ e; inactive learners keep their state."""
    agent = make(4, policy=policy, gamma=0.9, lam=0.5)
    q = _q_table(4)
    trace = _q_table(4, seed=4).abs()
    lr = torch.tensor([0.1, 0.2, 0.3, 0.4], dtype=torch.float64)
    state = {**agent.state(), "fis.consequents": q, "trace.consequents": trace, "lr": lr}
    obs, next_obs = observations(4, seed=1), observations(4, seed=2)
    action = torch.tensor([0, 1, 1, 0])
    t = Transition(obs, action, action, torch.ones(4, dtype=torch.float64), next_obs,
                   terminated=torch.tensor([False, True, False, False]),
                   truncated=torch.tensor([False, False, True, False]),
                   active=torch.tensor([True, True, True, False]))
    new, td_error = agent.learn(state, t)
    phi, phi_next = agent.fis.firing_strengths(obs), agent.fis.firing_strengths(next_obs)
    q_sa = (phi * q[torch.arange(4), :, action]).sum(-1)
    if policy == "vote":
        v_next = (phi_next * q.max(-1).values).sum(-1)
    else:
        v_next = torch.einsum("lr,lra->la", phi_next, q).max(-1).values
    expected = 1.0 + 0.9 * v_next * torch.tensor([1.0, 0.0, 1.0, 1.0], dtype=torch.float64) - q_sa
    torch.testing.assert_close(td_error, expected)
    grad = torch.zeros_like(q)
    grad[torch.arange(4), :, action] = phi
    e = 0.9 * 0.5 * trace + grad
    for k in range(3):
        torch.testing.assert_close(new["trace.consequents"][k], e[k])
        torch.testing.assert_close(new["fis.consequents"][k], q[k] + lr[k] * expected[k] * e[k])
    assert torch.equal(new["fis.consequents"][3], q[3]) and torch.equal(new["trace.consequents"][3], trace[3])


def test_begin_episode_schedules_and_clears_traces() -> None:
    agent = make(3, episodes=11, lr_start=0.1, lr_end=0.01, epsilon_start=0.2, epsilon_end=0.0)
    state = {**agent.state(), "trace.consequents": torch.ones(3, 81, 2, dtype=torch.float64)}
    mask = torch.tensor([True, False, True])
    new = agent.begin_episode(state, mask, torch.tensor([6, 6, 20]))
    torch.testing.assert_close(new["lr"], torch.tensor([0.055, 0.1, 0.01], dtype=torch.float64))
    torch.testing.assert_close(new["epsilon"], torch.tensor([0.1, 0.2, 0.0], dtype=torch.float64))
    assert new["trace.consequents"].sum((1, 2)).tolist() == [0.0, 162.0, 0.0]
    assert linear_schedule(1.0, 0.0, torch.tensor([1.0]), 1).item() == 1.0


def test_act_and_learn_trace_into_one_graph() -> None:
    """No branch on a tensor value: torch.compile(fullgraph=True) traces act and learn (dynamo only)."""
    agent = make(4)
    state = agent.state()
    obs = observations(4)
    action = agent.act(state, obs, torch.arange(4))
    t = Transition(obs, action, action, torch.ones(4, dtype=torch.float64), observations(4, seed=2),
                   torch.zeros(4, dtype=torch.bool), torch.zeros(4, dtype=torch.bool), torch.ones(4, dtype=torch.bool))
    act = torch.compile(agent.act, fullgraph=True, backend="eager")
    learn = torch.compile(agent.learn, fullgraph=True, backend="eager")
    assert torch.equal(act(state, obs, torch.arange(4)), action)
    new, td = learn(state, t)
    want, want_td = agent.learn(state, t)
    assert torch.equal(td, want_td) and torch.equal(new["fis.consequents"], want["fis.consequents"])


@pytest.mark.learning
def test_learns_cartpole_quickly() -> None:
    """Reduced budget: 8 learners with 3 sets per input (81 rules) and α from 0.1, 1,500 ticks (measured: 8-34
    episodes each; a learner that balances for 500 steps early plays fewer). A random policy lasts ~22 steps, the
    untrained greedy one (every q-value equal: always the first action) ~9; the greedy controllers after 1,500
    ticks last far longer (measured: a median of 169, every one above 85)."""
    agent, state, returns = train_cartpole(8, 100, ticks=1500, n_mfs=3, lr_start=0.1, lr_end=0.01)
    assert bool(((returns > 0).sum(1) >= 5).all())
    greedy = greedy_returns(agent, state, gymnasium_starts(20)).mean(1)
    assert greedy.median() > 100 and greedy.min() > 50


@pytest.mark.learning
def test_the_mirror_tied_q_function_passes_300_at_the_reduced_budget() -> None:
    """``symmetry=q`` (CartPole's default) at the reduced budget above: every transition teaches both sides of the
    mirror (measured: a median greedy return of 449 and 5 of 8 above 400, against 169 and 1 of 8 without it, the
    same seeds)."""
    agent, state, _ = train_cartpole(8, 100, ticks=1500, n_mfs=3, lr_start=0.1, lr_end=0.01, symmetry="q")
    greedy = greedy_returns(agent, state, gymnasium_starts(20)).mean(1)
    assert greedy.median() > 300 and int((greedy > 400).sum()) >= 3


@pytest.mark.slow
@pytest.mark.learning
def test_learns_cartpole() -> None:
    """The defaults at their budget, 16 learners (seeds 16-31) × 300 episodes: measured with a compiled copy of
    this loop, 13 of 16 final controllers at 475 or more over Gymnasium's 100 seeded starts; eagerly the rounding
    differs, so the check allows a few less."""
    agent, state, _ = train_cartpole(16, 300, seed=16)
    final = greedy_returns(agent, state, gymnasium_starts(100)).mean(1)
    assert int((final >= 475).sum()) >= 10 and final.median() >= 475


def test_the_trainer_trains_as_fuzzy_q_learnings_own_loop() -> None:
    """``python train.py game=cartpole`` plays the same agent through the engine (eagerly here: the same functions
    the compiled engine traces): every learner's returns and q-values equal, bit for bit, those of the plain loop
    of ``benchmarks/fql_cartpole.py`` (the same kernels on both sides)."""
    from conftest import compose

    from fuzzytorch.training import to_config
    from fuzzytorch.training.loop import Trainer

    cfg = to_config(compose(["game=cartpole", "learners=3", "train.episodes=4", "train.compile=false",
                             "train.progress=false", "eval.every=0", "method.n_mfs=3", "method.lr_start=0.1"]))
    trainer = Trainer(cfg)
    while bool(trainer.running.any()):
        trainer.step()
    assert cfg.method.symmetry == "q"  # CartPole's default: the mirror-tied Q-function
    _, state, returns = train_cartpole(3, 4, n_mfs=3, lr_start=0.1, symmetry="q")
    assert torch.equal(torch.from_numpy(trainer.returns), returns)
    assert torch.equal(trainer.agents["agent"].state()["fis.consequents"], state["fis.consequents"])


@pytest.mark.slow
@pytest.mark.learning
def test_train_py_meets_gymnasiums_threshold_on_cartpole(tmp_path) -> None:
    """``python train.py game=cartpole learners=16`` (its defaults: fuzzy Q-learning with its Q-function tied under
    the mirror, 300 episodes, compiled), scored by Gymnasium's own CartPole-v1 over its 100 seeded starts: measured,
    16 of 16 final controllers at Gymnasium's 475, median 500.0 [497.2, 500.0] (README, "Other environments"; the
    aim is 12 of 16; without the mirror 9 of 16)."""
    from conftest import compose

    from fuzzytorch.training import run

    results = run(compose(["game=cartpole", "learners=16", "train.compile=true", "train.progress=false"]), tmp_path)
    final = results["final_returns"]
    assert len(final) == 16 and sum(r >= 475 for r in final) >= 12 and sorted(final)[7] >= 475


def test_the_report_shows_the_median_learners_rules_and_its_policy_over_theta_and_theta_dot(tmp_path) -> None:
    """``python -m fuzzytorch.report.returns`` on a CartPole run: the median learner's rules as a table over the
    sets of (θ, θ̇) (x and ẋ at their middle set, Z) whose cells are the rule's greedy action and q-values, every
    rule in rules.csv, and the greedy policy plotted over (θ, θ̇) with x = ẋ = 0."""
    import csv

    import numpy as np
    from conftest import compose

    from fuzzytorch.report.returns import median_learner, plotted_inputs, policy_grid, returns_report
    from fuzzytorch.training import load_trainer, run

    overrides = ["game=cartpole", "learners=3", "train.episodes=3", "train.compile=false", "train.progress=false",
                 "eval.every=0", "eval.final_episodes=2", "game.max_steps=20", "method.n_mfs=3",
                 "method.lr_start=0.5"]
    results = run(compose(overrides), tmp_path)
    text = returns_report(tmp_path, tmp_path / "report", threshold=475.0).read_text()
    k = median_learner(results["final_returns"])
    agent = load_trainer(tmp_path / "last.pt").agents["agent"]
    q = agent.fis.consequents.detach()[k].reshape(3, 3, 3, 3, 2)  # (x, x_dot, theta, theta_dot, action)
    assert not torch.equal(q, torch.full_like(q, 100.0))  # it learned something to show
    assert f"median learner ({k}, final return {results['final_returns'][k]:.1f})" in text
    assert "| theta \\ theta_dot | N | Z | P |" in text and "x Z, x_dot Z" in text
    for i, label in enumerate("NZP"):  # row theta = label: x, x_dot at Z (index 1)
        cells = [f"{['left', 'right', 'tie'][int(q[1, 1, i, j].argmax()) if q[1, 1, i, j].diff() != 0 else 2]} "
                 f"({q[1, 1, i, j, 0]:.2f} / {q[1, 1, i, j, 1]:.2f})" for j in range(3)]
        assert f"| {label} | " + " | ".join(cells) + " |" in text
    with open(tmp_path / "report" / "rules.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 81 and list(rows[0]) == ["rule", "x", "x_dot", "theta", "theta_dot", "q_left", "q_right",
                                                 "greedy"]
    rule = 1 * 27 + 2 * 9 + 0 * 3 + 1  # x Z, x_dot P, theta N, theta_dot Z: the first input varying slowest
    assert [rows[rule][n] for n in ("x", "x_dot", "theta", "theta_dot")] == ["Z", "P", "N", "Z"]
    assert np.allclose([float(rows[rule]["q_left"]), float(rows[rule]["q_right"])], q[1, 2, 0, 1].tolist(),
                       rtol=1e-5)
    # the policy plot's slice: theta and theta_dot over their ranges, x = x_dot = 0; its actions are the agent's
    assert plotted_inputs(GAME, "agent") == (2, 3)
    obs, thetas, theta_dots = policy_grid(OBS_SPACE, (2, 3), points=5)
    assert torch.equal(obs[:, :2], torch.zeros(25, 2)) and thetas[:, 0].tolist() == pytest.approx(
        [-0.20944, -0.10472, 0.0, 0.10472, 0.20944], abs=1e-5) and theta_dots[0].tolist() == [-3.5, -1.75, 0, 1.75,
                                                                                              3.5]
    assert torch.equal(obs[7, 2:], torch.tensor([thetas[1, 0], theta_dots[0, 2]]))  # the first input slowest
    assert (tmp_path / "report" / "policy.png").exists() and "(The greedy action over (theta, theta_dot), " \
        "x = 0, x_dot = 0: the middle of their ranges)." in text
