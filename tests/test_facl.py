"""FACL and RGFACL: hand-computed updates, gradients against autograd, the engine (eager = compiled) in every case,
batch invariance, resume, bad options, and a reduced learning check for each."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from conftest import agent_begin, agent_learn, compose
from test_engine import CAPTURE_RADIUS, MAX_STEPS, START_EXTENT, TICKS, assert_same_training

from fuzzytorch import paper, rng
from fuzzytorch.agents import FACLAgent, FACLConfig, RGFACLAgent, RGFACLConfig
from fuzzytorch.agents.base import Transition
from fuzzytorch.nn import TSK
from fuzzytorch.training import Trainer, run, to_config
from fuzzytorch.training.config import Config, EvalConfig, GameConfig, TrainConfig

F64 = torch.float64
GAMMA, SIGMA = paper.QLFIS["gamma"], paper.QLFIS["exploration_std"]  # §6.2, FACL's defaults
ALPHA, BETA = 0.1 - 0.09 * 1 / 10, 0.01 - 0.009 * 1 / 10  # eqs. (38), (39) in episode 1 of 10
TABLE_II = paper.CAPTURE_TIMES[1]["classical"]


pytestmark = pytest.mark.usefixtures("one_thread")


# ---------------------------------------------------------------------------------------------- by hand
def firing(delta: float, delta_dot: float) -> list[float]:
    """Φ̄ of the initial sets by hand: δ at (−1, 0, 1) with σ 0.75, δ̇ at (−2, 0, 2) with σ 1.5, product t-norm,
    rule 3i + j for (δ set i, δ̇ set j), normalised."""
    mu_d = [math.exp(-(((delta - c) / 0.75) ** 2)) for c in (-1.0, 0.0, 1.0)]
    mu_dd = [math.exp(-(((delta_dot - c) / 1.5) ** 2)) for c in (-2.0, 0.0, 2.0)]
    w = [a * b for a in mu_d for b in mu_dd]
    return [x / sum(w) for x in w]


def dot(a: list[float], b: list[float]) -> float:
    return sum(x * y for x, y in zip(a, b, strict=True))


S, S2 = (0.3, -0.5), (0.2, 0.4)  # (δ, δ̇) at t and t + 1
CRITIC = [0.1 * r - 0.4 for r in range(9)]
ACTOR = [0.05 * (r - 4) for r in range(9)]
REWARD = 0.6
NOISE = [0.05, -0.05, 0.03]  # learner 0 explores up, learner 1 down: the sign of Δ (u' − u) differs


def hand_agent(cls, cfg, learners: int = 2):
    """An agent in episode 1 of 10 (α, β known) with the consequents above (the sets are the initial ones)."""
    agent = cls(cfg, learners, rng.learner_keys(0, learners), max_steer=0.5, episodes=10)
    agent_begin(agent, torch.ones(learners, dtype=torch.bool), torch.ones(learners, dtype=torch.int64))
    with torch.no_grad():
        agent.critic.consequents.copy_(torch.tensor(CRITIC, dtype=F64).view(1, 9, 1).expand(learners, 9, 1))
        agent.actor.consequents.copy_(torch.tensor(ACTOR, dtype=F64).view(1, 9, 1).expand(learners, 9, 1))
    return agent


def observation(delta_and_rate: tuple[float, float], learners: int) -> torch.Tensor:
    return torch.tensor([[*delta_and_rate, 5.0, 0.3]] * learners, dtype=F64)


def hand_transition(learners: int = 2, terminated: bool = False, truncated: bool = False,
                    active: list[bool] | None = None, reward: list[float] | None = None) -> Transition:
    u = dot(firing(*S), ACTOR)
    action = torch.tensor([u + n for n in NOISE[:learners]], dtype=F64)  # u' = u + n
    flag = torch.full((learners,), terminated), torch.full((learners,), truncated)
    return Transition(observation(S, learners), action, action,
                      torch.tensor(reward or [REWARD] * learners, dtype=F64), observation(S2, learners), *flag,
                      torch.tensor(active or [True] * learners))


def consequents(agent, which: str) -> torch.Tensor:
    return getattr(agent, which).consequents.detach()[..., 0]


@pytest.mark.parametrize("actor_update", ["sign", "linear"])
def test_facl_step_by_hand(actor_update):
    """Δ = r + γV(s') − V(s); c ← c + αΔΦ̄(s); w ← w + β sign(Δ n) Φ̄(s), or + β Δ n/σ Φ̄(s); the sets stay."""
    agent = hand_agent(FACLAgent, FACLConfig(actor_update=actor_update))
    sets = [p.detach().clone() for p in (agent.actor.antecedent.centers, agent.critic.antecedent.sigmas)]
    phi, phi2 = firing(*S), firing(*S2)
    both = torch.stack([observation(S, 2), observation(S2, 2)], dim=1)  # (L, 2, 4)
    values = torch.tensor([[dot(phi, CRITIC), dot(phi2, CRITIC)]] * 2, dtype=F64)
    torch.testing.assert_close(agent.value(agent.state(), both), values, rtol=0, atol=1e-15)
    assert agent.greedy(agent.state(), both)[:, 0].tolist() == pytest.approx([dot(phi, ACTOR)] * 2, abs=1e-15)
    td = agent_learn(agent, hand_transition())
    delta = REWARD + GAMMA * dot(phi2, CRITIC) - dot(phi, CRITIC)
    assert td.tolist() == pytest.approx([delta, delta], abs=1e-14)
    for k, n in enumerate(NOISE[:2]):
        signal = math.copysign(1.0, delta * n) if actor_update == "sign" else delta * n / SIGMA
        assert consequents(agent, "critic")[k].tolist() == pytest.approx(
            [c + ALPHA * delta * p for c, p in zip(CRITIC, phi, strict=True)], abs=1e-14)
        assert consequents(agent, "actor")[k].tolist() == pytest.approx(
            [w + BETA * signal * p for w, p in zip(ACTOR, phi, strict=True)], abs=1e-14)
    assert torch.equal(agent.actor.antecedent.centers, sets[0]) and torch.equal(agent.critic.antecedent.sigmas, sets[1])
    if actor_update == "sign":  # the two learners moved their actors by the same amount, in opposite directions
        moved = consequents(agent, "actor") - torch.tensor(ACTOR, dtype=F64)
        torch.testing.assert_close(moved[0], -moved[1], rtol=0, atol=1e-15)


@pytest.mark.parametrize(("terminated", "truncated", "bootstrap", "bootstraps"), [
    (True, False, True, False),  # capture: V(s') = 0
    (False, True, True, True),  # the time limit, bootstrapped (the default)
    (False, True, False, False),  # the time limit as terminal (bootstrap_on_truncation=false)
])
@pytest.mark.parametrize("cls", [FACLAgent, RGFACLAgent])
def test_the_next_value_is_zero_at_capture(cls, terminated, truncated, bootstrap, bootstraps):
    schema = FACLConfig if cls is FACLAgent else RGFACLConfig
    agent = hand_agent(cls, schema(bootstrap_on_truncation=bootstrap))
    td = agent_learn(agent, hand_transition(terminated=terminated, truncated=truncated))
    phi, phi2 = firing(*S), firing(*S2)
    delta = REWARD + (GAMMA * dot(phi2, CRITIC) if bootstraps else 0.0) - dot(phi, CRITIC)
    assert td.tolist() == pytest.approx([delta, delta], abs=1e-14)
    # RGFACL's residual term γ ∂V(s')/∂c = γ Φ̄(s') goes with V(s')
    direction = [p - (GAMMA * q if bootstraps and cls is RGFACLAgent else 0.0) for p, q in zip(phi, phi2, strict=True)]
    assert consequents(agent, "critic")[0].tolist() == pytest.approx(
        [c + ALPHA * delta * d for c, d in zip(CRITIC, direction, strict=True)], abs=1e-14)


def test_rgfacl_residual_term_by_hand():
    """c ← c + αΔ(Φ̄(s) − γΦ̄(s')): the critic's consequents follow the residual gradient."""
    agent = hand_agent(RGFACLAgent, RGFACLConfig())
    agent_learn(agent, hand_transition())
    phi, phi2 = firing(*S), firing(*S2)
    delta = REWARD + GAMMA * dot(phi2, CRITIC) - dot(phi, CRITIC)
    expected = [c + ALPHA * delta * (p - GAMMA * q) for c, p, q in zip(CRITIC, phi, phi2, strict=True)]
    assert consequents(agent, "critic")[1].tolist() == pytest.approx(expected, abs=1e-14)
    semi = [c + ALPHA * delta * p for c, p in zip(CRITIC, phi, strict=True)]  # what FACL's critic would do
    assert max(abs(a - b) for a, b in zip(expected, semi, strict=True)) > 1e-3


@pytest.mark.parametrize("actor_update", ["linear", "sign"])
def test_rgfacl_moves_every_parameter_along_its_autograd_gradient(actor_update):
    """Critic: φ − α ∂(½Δ²)/∂φ with Δ differentiated through V(s) and V(s') by autograd; actor: φ + β·signal·∂u/∂φ,
    for centres, widths and consequents, each learner by its own TD error."""
    agent = hand_agent(RGFACLAgent, RGFACLConfig(actor_update=actor_update), learners=3)
    gen = torch.Generator().manual_seed(3)
    with torch.no_grad():  # move the sets off their initial values so that every gradient is generic
        for p in (*agent.critic.antecedent.parameters(), *agent.actor.antecedent.parameters()):
            p.add_(0.1 * torch.randn(p.shape, dtype=F64, generator=gen))
    obs = torch.tensor([[0.3, -0.5, 5, 0], [-0.8, 1.0, 5, 0], [1.4, 0.2, 5, 0]], dtype=F64)
    next_obs = torch.tensor([[0.2, 0.4, 5, 0], [-0.6, 0.7, 5, 0], [1.1, -0.3, 5, 0]], dtype=F64)
    reward = torch.tensor([0.6, -0.2, 0.9], dtype=F64)
    noise = torch.tensor([0.05, -0.11, 0.02], dtype=F64)
    terminated = torch.tensor([False, False, True])

    critic, actor = dict(agent.critic.named_parameters()), dict(agent.actor.named_parameters())
    v, v_next = agent.critic(obs[:, :2])[:, 0], agent.critic(next_obs[:, :2])[:, 0]
    delta = reward + GAMMA * torch.where(terminated, 0.0, v_next) - v
    critic_grads = torch.autograd.grad((0.5 * delta**2).sum(), list(critic.values()))
    u = agent.actor(obs[:, :2])[:, 0]
    actor_grads = torch.autograd.grad(u.sum(), list(actor.values()))
    before = {k: p.detach().clone() for k, p in [*critic.items(), *(("a." + k, p) for k, p in actor.items())]}

    action = (u + noise).detach()
    td = agent_learn(agent, Transition(obs, action, action, reward, next_obs, terminated,
                                       torch.zeros(3, dtype=torch.bool), torch.ones(3, dtype=torch.bool)))
    torch.testing.assert_close(td, delta.detach(), rtol=0, atol=1e-14)
    assert len(set(td.tolist())) == 3
    signal = torch.sign(delta * noise) if actor_update == "sign" else delta * noise / SIGMA
    for (name, p), g in zip(critic.items(), critic_grads, strict=True):
        torch.testing.assert_close(p.detach(), before[name] - ALPHA * g, rtol=0, atol=1e-13, msg=name)
    for (name, p), g in zip(actor.items(), actor_grads, strict=True):
        scale = (BETA * signal).detach().view(-1, *[1] * (p.dim() - 1))
        torch.testing.assert_close(p.detach(), before["a." + name] + scale * g, rtol=0, atol=1e-13, msg=name)
        assert (p.detach() != before["a." + name]).any()


@pytest.mark.parametrize("cls", [FACLAgent, RGFACLAgent])
def test_inactive_and_non_finite_learners_are_not_updated(cls):
    schema = FACLConfig if cls is FACLAgent else RGFACLConfig
    agent = hand_agent(cls, schema(), learners=3)
    before = {k: v.clone() for k, v in agent.state().items()}
    t = hand_transition(3, active=[True, True, False], reward=[REWARD, float("nan"), REWARD])
    td = agent_learn(agent, t)
    assert math.isfinite(td[0]) and math.isnan(td[1]) and math.isfinite(td[2])  # reported, not applied
    for name, value in agent.state().items():
        assert torch.equal(value[1:], before[name][1:]), name
    assert (consequents(agent, "critic")[0] != torch.tensor(CRITIC, dtype=F64)).all()


def test_schedules_and_exploration():
    """α and β follow eqs. (38)-(39) per learner at its episode start; u' = u + σ n from the learner's key."""
    agent = FACLAgent(FACLConfig(exploration_decay="inverse_episode"), 3, rng.learner_keys(4, 3), max_steer=0.5,
                      episodes=20)
    agent_begin(agent, torch.tensor([True, True, False]), torch.tensor([1, 10, 20]))
    torch.testing.assert_close(agent.critic_lr, torch.tensor([0.1 - 0.09 / 20, 0.1 - 0.09 / 2, 0.0], dtype=F64))
    torch.testing.assert_close(agent.actor_lr, torch.tensor([0.01 - 0.009 / 20, 0.01 - 0.009 / 2, 0.0], dtype=F64))
    torch.testing.assert_close(agent.noise_std, torch.tensor([SIGMA, SIGMA / 10, SIGMA], dtype=F64))
    steps = torch.tensor([0, 7, 7])
    explored = agent.act(agent.state(), observation(S, 3), steps)  # K = 0: the action is the noise
    torch.testing.assert_close(explored, agent.noise_std * rng.normal(rng.learner_keys(4, 3), rng.EXPLORATION, steps))
    assert [p.shape for p in agent.critic.parameters()] == [(3, 9, 1), (3, 2, 3), (3, 2, 3)]
    torch.testing.assert_close(agent.critic.antecedent.centers, agent.actor.antecedent.centers, rtol=0, atol=0)


@pytest.mark.parametrize("cls", [FACLAgent, RGFACLAgent])
def test_a_tick_takes_the_layers_check_free_path(cls, monkeypatch):
    """act, greedy and learn never enter TSK.forward, whose input check is a host sync: the layer's entry point for
    users, not for a tick that the engine runs every step."""
    agent = hand_agent(cls, FACLConfig() if cls is FACLAgent else RGFACLConfig())
    x = observation(S, 2)
    checked = agent.actor(x[..., :2]).squeeze(-1), agent.critic(x[..., :2]).squeeze(-1)  # TSK.forward
    monkeypatch.setattr(TSK, "forward", lambda *args, **kwargs: pytest.fail("a tick called TSK.forward"))
    state = agent.state()
    torch.testing.assert_close(agent.greedy(state, x), checked[0], rtol=0, atol=0)
    torch.testing.assert_close(agent.value(state, x), checked[1], rtol=0, atol=0)
    noise = agent.act(state, x, torch.tensor([0, 1])) - checked[0]
    torch.testing.assert_close(noise, agent.noise_std * rng.normal(agent.keys, agent.stream, torch.tensor([0, 1]), F64))
    assert torch.isfinite(agent_learn(agent, hand_transition())).all()


# ---------------------------------------------------------------------------------------------- the engine
def facl_trainer(method, learners: int, case: int = 1, role: str = "pursuer", compile: bool = False,
                 episodes: int = 4) -> Trainer:
    """test_engine.make_trainer's short fast games (every time-limit end inside a chunk), any learning role."""
    game = GameConfig(name=f"case{case}", case=case, learners=role, max_steps=MAX_STEPS, capture_radius=CAPTURE_RADIUS)
    train = TrainConfig(episodes=1000, stop_after=episodes, progress=False, chunk=TICKS, compile=compile,
                        start_extent=START_EXTENT)
    return Trainer(Config(game=game, method=method, train=train, eval=EvalConfig(every=2), learners=learners))


ENGINE_CASES = [
    ("facl, case 1", FACLConfig(), 1, "pursuer"),
]
MORE_ENGINE_CASES = [  # (slow: each is a compile of its own)
    ("rgfacl, case 2", RGFACLConfig(), 2, "pursuer"),
    ("facl, both learn (case 3)", FACLConfig(), 3, "both"),
    ("rgfacl, evader only", RGFACLConfig(), 1, "evader"),
    ("facl, case 2, linear actor", FACLConfig(actor_update="linear"), 2, "pursuer"),
    ("facl, evader only, tuned sets", FACLConfig(tune_inputs=True), 3, "evader"),
    ("rgfacl, both learn (case 3)", RGFACLConfig(), 3, "both"),
    ("rgfacl, case 1, sign actor, terminal time limit",
     RGFACLConfig(actor_update="sign", bootstrap_on_truncation=False), 1, "pursuer"),
]


def check_compiled_matches_eager(method, case: int, role: str) -> None:
    # Two learning players amplify rounding fastest (test_engine.py): they play two episodes, the others four.
    episodes = 2 if role == "both" else 4
    eager = facl_trainer(method, 2, case, role, compile=False, episodes=episodes)
    compiled = facl_trainer(method, 2, case, role, compile=True, episodes=episodes)
    eager.train()
    compiled.train()
    assert not eager.engine.compiled and compiled.engine.compiled and compiled.engine.compile_seconds > 0
    assert eager.learning == compiled.learning == (["pursuer", "evader"] if role == "both" else [role])
    assert_same_training(eager, compiled, atol=1e-8)
    initial = facl_trainer(method, 2, case, role)
    for learner in eager.learning:  # they did learn
        after, before = eager.agents[learner].state(), initial.agents[learner].state()
        assert not torch.equal(after["actor.consequents"], before["actor.consequents"])
        assert not torch.equal(after["critic.consequents"], before["critic.consequents"])


@pytest.mark.parametrize(("label", "method", "case", "role"), ENGINE_CASES, ids=[c[0] for c in ENGINE_CASES])
def test_compiled_engine_matches_the_eager_one(label, method, case, role):
    check_compiled_matches_eager(method, case, role)


@pytest.mark.slow
@pytest.mark.parametrize(("label", "method", "case", "role"), MORE_ENGINE_CASES, ids=[c[0] for c in MORE_ENGINE_CASES])
def test_every_option_and_case_compiles_and_matches_eager(label, method, case, role):
    check_compiled_matches_eager(method, case, role)


# ---------------------------------------------------------------------------------------------- runs
@pytest.mark.parametrize("method", ["facl", pytest.param("rgfacl", marks=pytest.mark.slow)])
def test_learner_k_of_a_batch_is_the_single_run_with_seed_plus_k(method, small_overrides):
    base = [f"method={method}", "train.episodes=4", *small_overrides]
    batch = Trainer(to_config(compose([*base, "learners=3", "seed=5"])))
    batch.train()
    single = Trainer(to_config(compose([*base, "learners=1", "seed=7"])))
    single.train()
    np.testing.assert_array_equal(batch.capture_step[2], single.capture_step[0])
    np.testing.assert_array_equal(batch.returns[2], single.returns[0])
    state, alone = batch.agents["pursuer"].state(), single.agents["pursuer"].state()
    for name, value in alone.items():
        torch.testing.assert_close(state[name][2:], value, rtol=0, atol=0, msg=name)
    assert not torch.equal(state["actor.consequents"][2], state["actor.consequents"][1])


@pytest.mark.slow  # (a paused compiled run resumes to the straight one: tests/test_engine.py)
@pytest.mark.parametrize("method", ["facl", "rgfacl"])
def test_resume_equals_the_uninterrupted_run(method, tmp_path, small_overrides):
    base = [f"method={method}", "train.episodes=8", "learners=2", "eval.every=2", *small_overrides]
    straight = run(compose(base), tmp_path / "straight")
    first = run(compose([*base, "train.stop_after=4"]), tmp_path / "first")
    assert first["steps"] < straight["steps"]
    resumed = run(compose([*base, f"resume={tmp_path / 'first' / 'last.pt'}"]), tmp_path / "second")
    for r in (straight, resumed):
        r.pop("learning_time_s")
    assert resumed == straight
    a = torch.load(tmp_path / "straight" / "last.pt", weights_only=True)["trainer"]["agents"]["pursuer"]
    b = torch.load(tmp_path / "second" / "last.pt", weights_only=True)["trainer"]["agents"]["pursuer"]
    assert set(a) == set(b)
    assert {name for name in a if "rules." not in name} == {  # no trace: FACL keeps none
        "actor.consequents", "actor.antecedent.centers", "actor.antecedent.sigmas", "critic.consequents",
        "critic.antecedent.centers", "critic.antecedent.sigmas", "critic_lr", "actor_lr", "noise_std", "keys"}
    for name, value in a.items():
        torch.testing.assert_close(value, b[name], rtol=0, atol=0, msg=name)


BAD = [
    ("method=facl", "method.actor_update=tanh", "method.actor_update must be one of ['sign', 'linear'], got 'tanh'"),
    ("method=facl", "method.gamma=0", "method.gamma must be in (0, 1], got 0.0"),
    ("method=facl", "method.exploration_std=0", "method.exploration_std must be in (0, inf], got 0.0"),
    ("method=facl", "method.critic_lr_start=-1", "method.critic_lr_start must be in [0, inf], got -1.0"),
    ("method=facl", "method.exploration_decay=linear", "method.exploration_decay must be one of"),
    ("method=rgfacl", "method.actor_update=none", "method.actor_update must be one of"),
    ("method=rgfacl", "method.n_mfs=1", "method.n_mfs must be in [2, 9], got 1"),
    ("method=rgfacl", "method.mf_overlap=0", "method.mf_overlap must be in (0, inf], got 0.0"),
]


@pytest.mark.parametrize(("method", "override", "message"), BAD)
def test_bad_values_fail_at_composition_naming_the_key(method, override, message):
    with pytest.raises(ValueError) as info:
        to_config(compose([method, override]))
    assert message in str(info.value)


@pytest.mark.parametrize("override", ["method.lam=0.9", "method.critic_inputs=state"])
@pytest.mark.parametrize("method", ["facl", "rgfacl"])
def test_qlfis_only_keys_are_rejected(method, override):
    """FACL has no trace and a state-value critic: QLFIS's λ and critic inputs are not its options."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    with pytest.raises((HydraException, OmegaConfBaseException)) as info:
        compose([f"method={method}", override])
    assert f"Could not override '{override.split('=')[0]}'" in str(info.value)


def test_the_yaml_defaults_are_the_schemas():
    assert to_config(compose(["method=facl"])).method == FACLConfig()
    rgfacl = to_config(compose(["method=rgfacl"])).method
    assert rgfacl == RGFACLConfig() and (rgfacl.actor_update, rgfacl.tune_inputs) == ("linear", True)
    assert (FACLConfig().actor_update, FACLConfig().tune_inputs) == ("sign", False)


# ---------------------------------------------------------------------------------------------- learning
# The bound on the median best controller over 8 learners after 100 episodes (schedules compressed into them), and
# what was measured (case 1, compiled; (-6, 7), (-7, -7), (2, 4), (3, -8)):
#   facl    9.8 / 10.6 / 4.5 / 8.6 s: 10 % of classical (limits 10.56 / 11.44 / 4.95 / 9.35)
#   rgfacl 10.5 / 11.2 / 4.6 / 8.7 s: 15 % (limits 11.04 / 11.96 / 5.18 / 9.78); it converges more slowly here
#           (at 300 episodes 9.9 / 10.6 / 4.5 / 8.6)
LEARNING_BOUNDS = [("facl", 1.10), pytest.param("rgfacl", 1.15, marks=pytest.mark.slow)]


@pytest.mark.learning
@pytest.mark.parametrize(("method", "bound"), LEARNING_BOUNDS)
def test_learns_case_1_near_classical(method, bound, tmp_path):
    """Case 1, 8 learners, 100 episodes, compiled: 20-25 s each here (RGFACL ~40 s when its compile is not in
    torch's cache and the machine is busy).

    From K = 0 (an actor that drives straight on and catches nobody from these starts) both capture in nearly
    every episode after ~25 episodes; the check fails for a learner that does not learn or learns the wrong sign.
    """
    results = run(compose([f"method={method}", "learners=8", "train.episodes=100", "eval.every=10",
                           "train.progress=false", "train.compile=true"]), tmp_path)
    rows = [r for r in results["evaluation"] if r["pursuer"] == "learned" and r["controller"] == "best"]
    assert len(rows) == 4
    for row in rows:
        start = tuple(row["evader_start"])
        times = [t if t is not None else math.inf for t in row["capture_time_s"]]
        assert np.median(times) <= bound * TABLE_II[start], (start, row["capture_time_s"])
