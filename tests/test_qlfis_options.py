"""QLFIS's departures from the printed method: each option's step checked by hand, bad values refused,
the per-episode diagnostics (clipped actions, ``log.learners``), the ablation summary and the robust preset."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from conftest import agent_begin, agent_learn, compose

from fuzzytorch import paper, rng
from fuzzytorch.agents import QLFISAgent, QLFISConfig, Transition
from fuzzytorch.agents.qlfis import mirror_symmetric
from fuzzytorch.training import Trainer, run, to_config

F64 = torch.float64
TABLE_II = paper.CAPTURE_TIMES[1]["classical"]


def agent_with_a_critic(**options) -> QLFISAgent:
    """Two learners with a non-trivial critic and actor (random consequents from a fixed generator)."""
    agent = QLFISAgent(QLFISConfig(tune_inputs=False, **options), 2, rng.learner_keys(0, 2), max_steer=0.5,
                       episodes=10)
    g = torch.Generator().manual_seed(3)
    with torch.no_grad():
        agent.critic.consequents.copy_(torch.randn(agent.critic.consequents.shape, generator=g, dtype=F64) * 2)
        agent.actor.consequents.copy_(torch.randn(agent.actor.consequents.shape, generator=g, dtype=F64) * 0.2)
    agent_begin(agent, torch.tensor([True, True]), torch.tensor([1, 1]))
    return agent


def transition(action=(0.3, 0.9)) -> Transition:
    obs = torch.tensor([[0.4, -0.7, 5.0, 0.0], [-1.2, 1.5, 3.0, 0.0]], dtype=F64)
    next_obs = torch.tensor([[0.35, -0.5, 4.8, 0.0], [-1.0, 2.0, 2.9, 0.0]], dtype=F64)
    action = torch.tensor(action, dtype=F64)
    return Transition(obs, action, action.clamp(-0.5, 0.5), torch.tensor([0.6, -0.2], dtype=F64), next_obs,
                      torch.tensor([False, False]), torch.tensor([False, False]), torch.tensor([True, True]))


def hand_actor_step(agent: QLFISAgent, t: Transition, signal: str, explored: torch.Tensor) -> torch.Tensor:
    """Eq. (31) for the consequents, written out: ΔK_l = ξ · error · (u_c − u)/σ_n · w̄_l."""
    state = agent.state()
    u = agent.u(state, t.obs)
    firing = agent.actor.firing_strengths(t.obs[..., :2])  # w̄, (L, 9)
    q = agent.q(state, t.obs, t.applied)
    target = t.reward + paper.QLFIS["gamma"] * agent.q(state, t.next_obs, agent.u(state, t.next_obs))
    greedy = agent.q(state, t.obs, u.clamp(-0.5, 0.5))
    error = {"td_error": target - q, "advantage": q - greedy, "reward": t.reward,
             "value_td_error": target - greedy}[signal]
    return (agent.actor_lr * error * (explored - u) / agent.noise_std).unsqueeze(-1) * firing


@pytest.mark.parametrize("signal", ["td_error", "advantage", "reward", "value_td_error"])
def test_each_actor_signal_makes_eq_31_with_its_error(signal):
    agent = agent_with_a_critic(actor_signal=signal)
    t = transition()
    expected = agent.actor.consequents[..., 0].detach() + hand_actor_step(agent, t, signal, t.action)
    agent_learn(agent, t)
    torch.testing.assert_close(agent.actor.consequents[..., 0], expected, rtol=0, atol=1e-12)


def test_the_applied_action_replaces_the_exploring_one_in_the_actors_step():
    agent = agent_with_a_critic(actor_action="applied")
    t = transition(action=(0.3, 0.9))  # learner 1's 0.9 is applied as 0.5
    expected = agent.actor.consequents[..., 0].detach() + hand_actor_step(agent, t, "td_error", t.applied)
    agent_learn(agent, t)
    torch.testing.assert_close(agent.actor.consequents[..., 0], expected, rtol=0, atol=1e-12)


def test_bounded_consequents_stay_within_the_steering_limit():
    agent = agent_with_a_critic(bound_consequents=True, actor_lr_start=50.0)  # a huge step
    before = agent.actor.consequents.detach().clone()
    agent_learn(agent, transition())
    after = agent.actor.consequents.detach()
    assert after.abs().max() <= 0.5 and not torch.equal(after, before)
    unbounded = agent_with_a_critic(actor_lr_start=50.0)
    agent_learn(unbounded, transition())
    torch.testing.assert_close(after, unbounded.actor.consequents.detach().clamp(-0.5, 0.5))


def test_squashed_output_stays_within_the_limit_and_its_gradient_is_the_chain_rule():
    agent = QLFISAgent(QLFISConfig(actor_output="tanh"), 1, rng.learner_keys(0, 1), max_steer=0.5, episodes=10)
    with torch.no_grad():
        agent.actor.consequents.fill_(2.0)
        agent.actor.consequents[0, 4] = -0.3
    obs = torch.tensor([[0.2, -0.4, 3.0, 0.0]], dtype=F64)
    state = agent.state()
    raw = agent.actor(obs[:, :2])[..., 0]
    u, grads = agent.actor_output_and_gradients(state, obs)
    torch.testing.assert_close(u, 0.5 * torch.tanh(raw / 0.5))
    torch.testing.assert_close(agent.u(state, obs), u)
    assert float(u.abs().max()) < 0.5

    def squashed(params):
        return agent._squash(torch.func.functional_call(agent.actor, params, (obs[:, :2],))[..., 0]).sum()

    autograd = torch.func.grad(squashed)({k[len("actor."):]: v for k, v in state.items() if k.startswith("actor.")})
    for name, grad in grads.items():
        torch.testing.assert_close(grad, autograd[name], rtol=1e-10, atol=1e-12, msg=name)


def test_actor_warmup_holds_the_actor_still_for_its_episodes():
    agent = QLFISAgent(QLFISConfig(actor_warmup=3), 3, rng.learner_keys(0, 3), max_steer=0.5, episodes=10)
    state = agent.begin_episode(agent.state(), torch.tensor([True, True, True]), torch.tensor([1, 3, 4]))
    torch.testing.assert_close(state["actor_lr"], torch.tensor([0.0, 0.0, 0.01 - 0.009 * 0.4], dtype=F64))
    torch.testing.assert_close(state["critic_lr"], 0.1 - 0.09 * torch.tensor([0.1, 0.3, 0.4], dtype=F64))


def test_the_symmetric_actor_is_odd_in_its_inputs():
    agent = agent_with_a_critic(symmetry="actor")
    agent_learn(agent, transition())
    k = agent.actor.consequents[..., 0].detach()
    torch.testing.assert_close(k, -k.flip(-1))
    assert k.abs().max() > 0
    obs = torch.tensor([[0.3, -1.1, 1.0, 0.0], [2.0, 0.4, 1.0, 0.0]], dtype=F64)
    mirrored = obs * torch.tensor([-1.0, -1.0, 1.0, 1.0], dtype=F64)
    state = agent.state()
    torch.testing.assert_close(agent.u(state, mirrored), -agent.u(state, obs))
    sets = mirror_symmetric({"consequents": torch.zeros(1, 9, 1, dtype=F64),
                             "antecedent.centers": torch.tensor([[[-1.2, 0.1, 0.8], [-2.0, 0.0, 2.0]]], dtype=F64),
                             "antecedent.sigmas": torch.tensor([[[0.5, 0.7, -0.9], [1.0, 1.0, 1.0]]], dtype=F64)})
    torch.testing.assert_close(sets["antecedent.centers"], torch.tensor([[[-1.0, 0.0, 1.0], [-2.0, 0.0, 2.0]]],
                                                                        dtype=F64))
    torch.testing.assert_close(sets["antecedent.sigmas"], torch.tensor([[[0.7, 0.7, 0.7], [1.0, 1.0, 1.0]]],
                                                                       dtype=F64))


def test_with_the_distance_the_symmetric_actor_mirrors_delta_and_delta_dot_but_not_the_distance():
    """(δ, δ̇, D) → (−δ, −δ̇, D): u changes sign; the distance's sets (0 … 2 d) are left as they are."""
    cfg = QLFISConfig(symmetry="actor")
    agent = QLFISAgent(cfg, learners=2, keys=rng.learner_keys(3, 2), max_steer=1.0, episodes=100,
                       distance_range=1.1)
    assert agent.actor.in_features == 3 and agent.critic.in_features == 4  # (δ, δ̇, D) and (δ, δ̇, D, a)
    initial = agent.state()["actor.antecedent.centers"][0, 2]
    torch.testing.assert_close(initial, torch.tensor([0.0, 0.55, 1.1], dtype=F64))
    agent_begin(agent, torch.tensor([True, True]), torch.tensor([1, 1]))
    near = transition()
    near = near._replace(obs=near.obs * torch.tensor([1.0, 1.0, 0.1, 1.0], dtype=F64),
                         next_obs=near.next_obs * torch.tensor([1.0, 1.0, 0.1, 1.0], dtype=F64))  # D 0.3-0.5 m
    for _ in range(3):
        agent_learn(agent, near)
    state = agent.state()
    assert state["actor.consequents"].abs().max() > 0
    obs = torch.tensor([[[0.3, -1.1, 0.2, 0.0], [2.0, 0.4, 0.9, 0.0]]] * 2, dtype=F64)
    mirrored = obs * torch.tensor([-1.0, -1.0, 1.0, 1.0], dtype=F64)
    torch.testing.assert_close(agent.u(state, mirrored), -agent.u(state, obs))
    far = obs.clone()
    far[..., 2] = 5.0
    assert not torch.allclose(agent.u(state, far), agent.u(state, obs))  # the actor sees D
    centers = state["actor.antecedent.centers"]  # tuned (eq. (29)), then projected
    torch.testing.assert_close(centers[:, :2], -centers[:, :2].flip(-1))
    torch.testing.assert_close(centers[:, 2], torch.tensor([[0.0, 0.55, 1.1]] * 2, dtype=F64), atol=1e-3, rtol=0)


@pytest.mark.parametrize("critic_inputs", ["state", "state_action"])
def test_the_symmetric_critic_is_even_in_its_inputs(critic_inputs):
    agent = agent_with_a_critic(symmetry="actor_critic", critic_inputs=critic_inputs)
    agent_learn(agent, transition())
    k = agent.critic.consequents[..., 0].detach()
    torch.testing.assert_close(k, k.flip(-1))
    obs = torch.tensor([[0.3, -1.1, 1.0, 0.0], [2.0, 0.4, 1.0, 0.0]], dtype=F64)
    mirrored = obs * torch.tensor([-1.0, -1.0, 1.0, 1.0], dtype=F64)
    a = torch.tensor([0.2, -0.4], dtype=F64)
    state = agent.state()
    torch.testing.assert_close(agent.q(state, mirrored, -a), agent.q(state, obs, a))
    from fuzzytorch.agents import DaiConfig

    with pytest.raises(ValueError, match=r"method\.symmetry must be one of"):
        DaiConfig(symmetry="actor_critic")


def test_the_printed_defaults_are_unchanged():
    cfg = QLFISConfig()
    assert (cfg.actor_signal, cfg.actor_action, cfg.actor_output, cfg.bound_consequents, cfg.actor_warmup,
            cfg.symmetry, cfg.critic_inputs, cfg.tune_inputs) == (
        "td_error", "exploring", "linear", False, 0, "none", "state_action", True)


@pytest.mark.parametrize(("override", "message"), [
    ("method.actor_signal=critic", "method.actor_signal must be one of"),
    ("method.actor_action=noisy", "method.actor_action must be one of"),
    ("method.actor_output=sigmoid", "method.actor_output must be one of"),
    ("method.actor_warmup=-1", r"method.actor_warmup must be in \[0, inf\]"),
    ("method.symmetry=left", "method.symmetry must be one of"),
    ("game.capture=continuous", "game.capture must be one of"),
    ("log.learners=[-1]", "log.learners must be a list of learner indices"),
    ("log.learners=[4]", r"log.learners must be in \[0, 1\]"),
])
def test_bad_values_of_the_new_options_fail_naming_the_key(override, message):
    with pytest.raises(ValueError, match=message):
        to_config(compose(["learners=2", override]))


def test_clipped_actions_are_counted_per_episode_and_recorded_per_learner(small_overrides):
    agent = agent_with_a_critic()
    agent_learn(agent, transition(action=(0.3, 0.9)))
    agent_learn(agent, transition(action=(-0.7, 0.1)))
    assert agent.episode_clipped.tolist() == [1.0, 1.0]
    agent_begin(agent, torch.tensor([True, False]), torch.tensor([2, 2]))
    assert agent.episode_clipped.tolist() == [0.0, 1.0]

    trainer = Trainer(to_config(compose(["learners=2", "train.episodes=3", "train.compile=false", "eval.every=0",
                                         *small_overrides])))
    trainer.agents["pursuer"].actor.consequents.data.fill_(0.47)  # beyond the limit whenever the noise is > 0.03
    trainer.train()
    share = trainer.agent_stats["pursuer"]["clipped"]
    assert share.shape == (2, 3) and np.isfinite(share).all()
    assert ((share > 0.1) & (share < 1.0)).any()


def test_chosen_learners_get_their_own_tensorboard_scalars(tmp_path, small_overrides):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run(compose(["learners=3", "train.episodes=4", "log.learners=[1,2]", "train.compile=false", *small_overrides]),
        tmp_path)
    events = EventAccumulator(str(tmp_path / "tensorboard"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    for k in (1, 2):
        for tag in ("losses/td_error", "pursuer/clipped_share", "pursuer/consequents/P_Z", "pursuer/centers/delta_N",
                    "pursuer/sigmas/delta_dot_P"):
            assert f"learner_{k}/{tag}" in tags
    assert not any(t.startswith("learner_0/") for t in tags)
    assert "charts/pursuer_clipped_share" in tags
    trainer_k = torch.load(tmp_path / "last.pt", weights_only=True)["trainer"]
    consequents = trainer_k["records"]["watched"]["pursuer"]["actor.consequents"]  # (2 watched, 4 episodes, 9, 1)
    logged = [e.value for e in events.Scalars("learner_2/pursuer/consequents/P_Z")]
    np.testing.assert_allclose(logged, consequents[1, :, 7, 0].numpy(), rtol=1e-6)


def shares_within_classical(results: dict, tolerance: float = 0.05) -> tuple[int, int]:
    """(learners whose final controller is within ``tolerance`` of classical at every start, learners that capture
    from no start)."""
    rows = [r for r in results["evaluation"] if r["pursuer"] == "learned" and r["controller"] == "final"]
    times = np.array([[math.inf if t is None else t for t in r["capture_time_s"]] for r in rows]).T  # (L, S)
    classical = np.array([TABLE_II[tuple(r["evader_start"])] for r in rows])
    within = int((times <= (1 + tolerance) * classical + 1e-9).all(1).sum())
    return within, int(np.isinf(times).all(1).sum())


@pytest.mark.learning
@pytest.mark.slow
def test_the_robust_preset_learns_case_1_with_a_reduced_budget(tmp_path):
    """Case 1, 16 learners (seeds 0-15), 300 episodes, compiled (~30 s).  Measured: the preset puts 9 of 16 final
    controllers within 5 % of classical at all four Table II starts (7 capture from no start yet: the schedules of
    eqs. (38)-(39) end at episode 300, and at this budget they have no time to recover; at 1000 episodes all 32 of
    seeds 0-31 are within 5 %), the printed method 0 of 16.  The bar of 6 fails for the printed method."""
    results = run(compose(["method=qlfis_robust", "learners=16", "train.episodes=300", "eval.every=0",
                           "train.progress=false", "train.compile=true"]), tmp_path)
    within, _ = shares_within_classical(results)
    assert within >= 6, within


@pytest.mark.learning
@pytest.mark.slow
def test_the_robust_preset_learns_case_1_close_to_classical_every_time(tmp_path):
    """Case 1, 16 learners (seeds 0-15), the paper's 1000 episodes (~1 min).  Measured: 16 of 16 final
    controllers within 5 % of classical at all four starts, none collapsed (the printed method at 32 seeds: see
    docs/ablation.md)."""
    results = run(compose(["method=qlfis_robust", "learners=16", "eval.every=0", "train.progress=false",
                           "train.compile=true"]), tmp_path)
    within, collapsed = shares_within_classical(results)
    assert within >= 15 and collapsed == 0, (within, collapsed)


def _fake_run(path, cell: str | None, method: str, times: list[list[float | None]]) -> None:
    """A run directory as train.py writes it: results.json (learners × Table II starts) and Hydra's overrides."""
    import json

    starts = list(TABLE_II)
    rows = [{"evader_start": list(s), "pursuer": "learned", "evader": "classical", "controller": c,
             "capture_time_s": [t[j] for t in times]} for c in ("final", "best") for j, s in enumerate(starts)]
    rows += [{"evader_start": list(s), "pursuer": "classical", "evader": "classical", "controller": "final",
              "capture_time_s": [TABLE_II[s]]} for s in starts]
    path.mkdir(parents=True)
    (path / "results.json").write_text(json.dumps({
        "game": "case1", "method": method, "seed": 0, "learners": len(times), "episodes": 10,
        "learning_time_s": 12.0, "steps": 100, "evaluation": rows, "diverged": []}))
    (path / ".hydra").mkdir()
    (path / ".hydra" / "overrides.yaml").write_text(
        (f"- +ablation={cell}\n" if cell else "") + "- game=case1\n- learners=2\n")


def test_the_ablation_table_counts_each_cells_learners(tmp_path):
    from fuzzytorch import ablation

    _fake_run(tmp_path / "0", "swept", "qlfis", [[9.6, 10.4, 4.5, 8.5], [10.5, 10.4, 4.5, None]])
    _fake_run(tmp_path / "1", None, "qlfis_robust", [[9.6, 10.9, 4.7, 8.9], [None, None, None, None]])
    cells = {c.cell: c for c in ablation.summarise_sweep(tmp_path)}
    assert set(cells) == {"swept", "qlfis_robust"}
    swept, robust = cells["swept"], cells["qlfis_robust"]
    assert (swept.learners, swept.final_within, swept.final_all_capture, swept.final_collapsed) == (2, 0.5, 0.5, 0.0)
    assert swept.median_excess is None  # one of two learners misses a start: the median is a miss
    # within 5 % needs every start: 10.9 / 10.4 = 1.048 and 4.7 / 4.5 = 1.044 pass, 8.9 / 8.5 = 1.047 passes
    assert (robust.final_within, robust.final_collapsed) == (0.5, 0.5)
    assert swept.sign_pattern is None  # no checkpoint to read the decision tables from
    table = ablation.markdown_table(list(cells.values()))
    assert "| swept | 2 | 50 % |" in table


def test_the_sign_pattern_is_the_papers_on_its_clear_entries():
    from fuzzytorch import ablation
    from fuzzytorch.paper import DECISION_TABLES as PAPER_DECISION_TABLES

    table_i = np.array(PAPER_DECISION_TABLES[(1, "pursuer")][1]).reshape(1, 9)
    flipped_small = table_i.copy()
    flipped_small[0, [2, 4, 6]] *= -1  # K(N,P), K(Z,Z), K(P,N): below 0.1 in Table I, their signs do not count
    reversed_table = -table_i
    result = ablation.sign_pattern_matches(np.concatenate([table_i, flipped_small, reversed_table]),
                                           PAPER_DECISION_TABLES[(1, "pursuer")][1])
    assert result.tolist() == [True, True, False]
