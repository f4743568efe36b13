"""Angle inputs: a fuzzy agent on Pendulum-v1 may see the angle θ = atan2(sin θ, cos θ) in place of its sine and
cosine (``method.inputs=[theta,theta_dot]``: 3 × 3 = 9 rules, or ``method.n_mfs=[5,3]`` for 15 with QLFIS's state
critic), still playing Gymnasium's own observations (cos θ, sin θ, θ̇), so Gymnasium's env scores it unchanged.
The game's default stays the three observations (README: the angle's rule bases did not reach -200)."""

from __future__ import annotations

import math
import re

import pytest
import torch
from conftest import compose

from fuzzytorch import rng
from fuzzytorch.agents.inputs import fuzzy_inputs
from fuzzytorch.agents.qlfis import mirror_symmetric
from fuzzytorch.games.classic import Pendulum, angle_normalize
from fuzzytorch.games.protocol import Box
from fuzzytorch.training import to_config

ANGLE = ["game=pendulum", "method.inputs=[theta,theta_dot]"]


def pendulum_inputs(n_mfs=3, ranges=None):
    game = Pendulum()
    return fuzzy_inputs(game.observation_space(), ("theta", "theta_dot"), n_mfs, 0.75, ranges, game.mirrored())


def test_theta_is_atan2_of_the_sine_and_cosine_on_hand_worked_states():
    """θ of observations (cos θ, sin θ, θ̇): the quadrants' axes exactly (atan2's exact cases), and the bottom on
    both sides: θ = π from sin θ = +0, −π from sin θ = −0 (the wrap of the torch game's θ, which is not wrapped)."""
    obs = torch.tensor([[1.0, 0.0, 0.5], [0.0, 1.0, -1.0], [-1.0, 0.0, 2.0], [0.0, -1.0, -8.0], [-1.0, -0.0, 8.0]],
                       dtype=torch.float64)
    x = pendulum_inputs()(obs)
    assert x.shape == (5, 2) and x.dtype == torch.float64
    assert x[:, 0].tolist() == [0.0, math.pi / 2, math.pi, -math.pi / 2, -math.pi]
    assert x[:, 1].tolist() == obs[:, 2].tolist()  # θ̇ passes through
    half = math.sqrt(0.5)  # 45 degrees below the top on the negative side
    assert pendulum_inputs()(torch.tensor([half, -half, 0.0], dtype=torch.float64))[0].item() == \
        pytest.approx(-math.pi / 4, rel=1e-15)


def test_theta_is_the_games_wrapped_angle_and_keeps_batch_shapes():
    """On the game's own observations θ is ``angle_normalize`` of the state's θ (the same angle in [-π, π), to
    rounding) for angles many turns away; batches ``(L, *, 3)`` give ``(L, *, 2)``."""
    game = Pendulum()
    theta = torch.linspace(-20.0, 20.0, 101, dtype=torch.float64)
    state = game.initial_state(torch.stack([theta, torch.zeros_like(theta)], dim=-1))
    seen = pendulum_inputs()(game.observe(state)["agent"])[:, 0]
    torch.testing.assert_close(seen, angle_normalize(theta), rtol=0, atol=1e-13)
    assert pendulum_inputs()(torch.zeros(4, 7, 3, dtype=torch.float32)).shape == (4, 7, 2)


def test_the_angles_sets_span_minus_pi_to_pi_and_are_mirrored_as_its_sine():
    inputs = pendulum_inputs(n_mfs=5)
    assert inputs.names == ("theta", "theta_dot") and inputs.mirrored == (True, True)
    torch.testing.assert_close(inputs.centers[0], torch.linspace(-math.pi, math.pi, 5, dtype=torch.float64))
    assert inputs.sigmas[0].tolist() == [0.75 * math.pi / 2] * 5
    assert inputs.centers[1].tolist() == [-8.0, -4.0, 0.0, 4.0, 8.0]
    narrow = pendulum_inputs(ranges={"theta": (-1.0, 1.0)})
    assert narrow.centers[0].tolist() == [-1.0, 0.0, 1.0]
    # the observations alone, as before: no angle, a slice of the observation
    plain = fuzzy_inputs(Pendulum().observation_space(), None, 3, 0.75, None, Pendulum().mirrored())
    assert plain.names == ("cos_theta", "sin_theta", "theta_dot") and plain.angles is None


@pytest.mark.parametrize(("n_mfs", "rules"), [("3", 9), ("[5,3]", 15)])
def test_qlfis_robust_on_theta_made_odd_by_the_mirror_projection_is_odd_in_gymnasiums_observations(n_mfs, rules):
    """``qlfis_robust`` on (θ, θ̇): actor and state critic of ``rules`` rules (one count per input allowed for a
    state critic); its actor made odd by the mirror projection (per-input counts too) is odd in the observations
    it is fed, u(cos θ, −sin θ, −θ̇) = −u(cos θ, sin θ, θ̇)."""
    from fuzzytorch.training.loop import Trainer

    cfg = to_config(compose([*ANGLE, f"method.n_mfs={n_mfs}", "learners=3", "train.compile=false"]))
    agent = Trainer(cfg).agents["agent"]
    assert agent.actor.n_rules == agent.critic.n_rules == rules
    assert agent.actor.input_names == agent.critic.input_names == ["theta", "theta_dot"]
    state = agent.state()
    actor = {k[len("actor."):]: v for k, v in state.items() if k.startswith("actor.")}
    torch.manual_seed(0)
    actor["consequents"] = torch.randn_like(actor["consequents"])
    odd = mirror_symmetric(actor, mirrored=agent.actor_mirror, counts=agent.inputs.counts)
    torch.testing.assert_close(odd["antecedent.centers"], actor["antecedent.centers"], rtol=0, atol=1e-15)
    state.update({f"actor.{k}": v for k, v in odd.items()})
    theta = torch.rand(3, 50, dtype=torch.float64) * 6 - 3
    obs = torch.stack([theta.cos(), theta.sin(), torch.randn(3, 50, dtype=torch.float64) * 4], dim=-1)
    mirrored = obs * torch.tensor([1.0, -1.0, -1.0], dtype=torch.float64)
    torch.testing.assert_close(agent.u(state, mirrored), -agent.u(state, obs), rtol=0, atol=1e-12)
    assert agent.u(state, obs).abs().max() > 0.1  # not odd because it is zero


def test_mirror_projection_with_per_input_counts_mirrors_each_inputs_own_sets():
    """Counts (3, 2): input 0's three centres become odd about 0, input 1's two (its third place, unused, repeats
    its last); the 6 consequents ``(a, b; c, d; e, f)`` on the grid become ``(k - k_flipped) / 2``."""
    params = {"consequents": torch.arange(6.0, dtype=torch.float64).view(1, 6, 1),
              "antecedent.centers": torch.tensor([[[-1.0, 0.2, 1.4], [-2.0, 1.0, 1.0]]], dtype=torch.float64),
              "antecedent.sigmas": torch.tensor([[[0.5, 0.7, 0.9], [1.0, 3.0, 3.0]]], dtype=torch.float64)}
    out = mirror_symmetric(params, counts=(3, 2))
    assert out["antecedent.centers"].tolist() == [[[-1.2, 0.0, 1.2], [-1.5, 1.5, 1.5]]]
    assert out["antecedent.sigmas"].tolist() == [[[0.7, 0.7, 0.7], [2.0, 2.0, 2.0]]]
    assert out["consequents"].flatten().tolist() == [-2.5, -1.5, -0.5, 0.5, 1.5, 2.5]


def test_an_action_critic_still_takes_one_count():
    with pytest.raises(ValueError, match=r"method.n_mfs=\[5, 3\]: one count per input is FACL's and RGFACL's"):
        to_config(compose([*ANGLE, "method=qlfis", "method.n_mfs=[5,3]"]))


def test_the_default_sees_the_three_observations():
    """The game's default: the three observations (27 rules with 3 sets), no angle."""
    from fuzzytorch.training.loop import Trainer

    for extra in ([], ["method.inputs=[cos_theta,sin_theta,theta_dot]"]):
        agent = Trainer(to_config(compose(["game=pendulum", "learners=2", "train.compile=false", *extra]))
                        ).agents["agent"]
        assert agent.actor.n_rules == 27 and agent.inputs.angles is None


@pytest.mark.parametrize(("overrides", "unknown"), [
    (["method.inputs=[phi,theta_dot]"], "['phi']"),
    (["method=facl", "method.inputs=[theta,omega]"], "['omega']"),
    (["+method.ranges.psi=[-1,1]"], "['psi']"),
])
def test_unknown_input_names_are_refused_at_composition(overrides, unknown):
    known = "['cos_theta', 'sin_theta', 'theta_dot', 'theta']"
    with pytest.raises(ValueError, match=re.escape(f"method.inputs and method.ranges name inputs of {known} (agent "
                                                   f"of game=pendulum), got {unknown}")):
        to_config(compose(["game=pendulum", *overrides]))


@pytest.mark.parametrize(("game", "overrides", "role", "known"), [
    ("case1", ["method=facl", "method.inputs=[foo,delta]"], "pursuer", "['delta', 'delta_dot', 'D', 'psi']"),
    ("multi_pursuer", ["+method.ranges.zzz=[-1,1]"], "pursuer_0", None),
    ("multi_pursuer", ["method.inputs=[zzz]"], "pursuer_0", None),
])
def test_unknown_input_names_are_refused_at_composition_on_every_game(game, overrides, role, known):
    """Before the set counts are checked (a wrong name, not a wrong count, is what the message says)."""
    message = "method.inputs and method.ranges name inputs of " + (re.escape(known) if known else r"\[.*\]")
    with pytest.raises(ValueError, match=message + re.escape(f" ({role} of game={game}), got ['")):
        to_config(compose([f"game={game}", *overrides]))


@pytest.mark.parametrize("angles", [(("cos_x", "sin_x", "cos_x"),), (("theta", "sin_theta", "nope"),),
                                    (("t", "cos_x"),), (("t", "sin_x", "sin_x"),),
                                    (("t", "sin_x", "cos_x"), ("t", "cos_x", "sin_x"))])
def test_a_box_refuses_an_angle_not_made_of_its_coordinates(angles):
    with pytest.raises(ValueError, match=r"Box.angles needs \(name, sine's name, cosine's name\)"):
        Box(("cos_x", "sin_x"), (-1.0, -1.0), (1.0, 1.0), angles=angles)


def test_the_angle_traces_into_one_graph_without_a_break():
    """atan2 inside the agent's inputs traces into one graph (dynamo's fullgraph, no inductor here): what the
    engine's compile needs of it."""
    inputs = pendulum_inputs()
    obs = Pendulum().observe(Pendulum().reset(rng.learner_keys(0, 8), torch.zeros(8, dtype=torch.int64)))["agent"]
    compiled = torch.compile(lambda o: inputs(o) * 2.0, fullgraph=True, backend="eager")
    torch.testing.assert_close(compiled(obs), inputs(obs) * 2.0, rtol=0, atol=0)
