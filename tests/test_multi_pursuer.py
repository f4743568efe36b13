"""The multi-pursuer game (several pursuers, a faster evader): geometry, ends, determinism, the protocol, PettingZoo,
the trainer's results, and a learning check."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import torch
from conftest import compose
from pettingzoo.test import parallel_api_test, parallel_seed_test

from fuzzytorch import rng
from fuzzytorch.agents.actor_critic import configured_inputs
from fuzzytorch.agents.base import Transition
from fuzzytorch.agents.dai import DaiConfig
from fuzzytorch.agents.facl import FACLAgent, FACLConfig
from fuzzytorch.games.checks import check_game
from fuzzytorch.games.multi_parallel import MultiPursuerParallelEnv
from fuzzytorch.games.multi_pursuer import ClassicalPursuer, MultiPursuerGame, MultiPursuerState, intercept, play
from fuzzytorch.training import Trainer, to_config
from fuzzytorch.training.results import build_results

RATIO = 1.4


def test_intercept_heading_meets_the_evader_on_its_path():
    # The evader at the origin heading along +x at 1.4 m/s; the pursuer at (10, 5), 1 m/s.  By hand:
    # β = atan2(5, 10) = 0.4636, s = 1.4 sin β = 0.6261, heading = atan2(-5, -10) + asin(s) = -2.6779 + 0.6764.
    feasible, heading = intercept(torch.tensor([[10.0, 5.0]], dtype=torch.float64), torch.zeros(2, dtype=torch.float64),
                                  torch.tensor(0.0, dtype=torch.float64), RATIO)
    beta = math.atan2(5, 10)
    want = math.atan2(-5, -10) + math.asin(RATIO * math.sin(beta))
    assert bool(feasible[0]) and float(heading[0]) == pytest.approx(want, abs=1e-12)
    assert want == pytest.approx(-2.0015, abs=1e-4)
    t = 5.0 / -math.sin(want)  # the pursuer reaches the evader's path (y = 0) at t = 5.50 s ...
    assert 10.0 + t * math.cos(want) == pytest.approx(RATIO * t, abs=1e-9)  # ... where the evader is then


@pytest.mark.parametrize(("pursuer", "feasible"), [
    ((10.0, 5.0), True),   # ahead, in the evader's Apollonius cone
    ((-10.0, 5.0), False),  # behind: |β| = 2.68 > π/2
    ((1.0, 10.0), False),  # beside: |1.4 sin β| = 1.39 > 1
    ((10.0 * math.cos(0.795), 10.0 * math.sin(0.795)), True),  # just inside the cone's edge asin(1/1.4) = 0.7956
    ((10.0 * math.cos(0.797), 10.0 * math.sin(0.797)), False),  # just outside it
])
def test_feasibility_is_the_apollonius_cone_ahead_of_the_evader(pursuer, feasible):
    got, _ = intercept(torch.tensor([pursuer], dtype=torch.float64), torch.zeros(2, dtype=torch.float64),
                       torch.tensor(0.0, dtype=torch.float64), RATIO)
    assert bool(got[0]) is feasible


def test_the_matlab_start_and_the_encirclement_condition():
    game = MultiPursuerGame(pursuers=3, start="matlab")
    state = game.reset(rng.learner_keys(0, 2), torch.zeros(2, dtype=torch.int64))
    assert state.pursuers[0, :, :2].tolist() == [[-5.0, 5.0], [10.0, 10.0], [0.0, -5.0]]
    assert state.evader[1].tolist() == [0.0, 0.0, 0.4] and state.pursuers[..., 2].abs().sum() == 0
    assert [MultiPursuerGame(n).encircles() for n in (2, 3, 4, 5)] == [False, False, True, True]  # π/asin(1/1.4)=3.95
    with pytest.raises(ValueError, match=r"game.start=matlab is the start of 3 pursuers"):
        MultiPursuerGame(pursuers=4, start="matlab")
    with pytest.raises(ValueError, match=r"game.pursuers must be in"):
        MultiPursuerGame(pursuers=0)


def test_ring_starts_put_each_pursuer_in_its_own_sector():
    game = MultiPursuerGame(pursuers=4, ring=(5.0, 10.0))
    state = game.reset(rng.learner_keys(3, 64), torch.arange(64))
    p = state.pursuers[..., :2]
    radius, angle = p.norm(dim=-1), torch.atan2(p[..., 1], p[..., 0])
    assert bool(((radius >= 5.0) & (radius <= 10.0)).all())
    want = torch.tensor([0.25, 0.75, -0.75, -0.25], dtype=torch.float64) * math.pi
    assert torch.allclose(angle, want.expand_as(angle), atol=1e-12)
    assert state.evader[..., 2].std() > 1.0  # uniform headings in [-π, π): std π/√3 = 1.81


def test_a_start_inside_the_capture_radius_ends_at_once():
    game = MultiPursuerGame(pursuers=3)
    state = game.reset(rng.learner_keys(0, 5), torch.zeros(5, dtype=torch.int64))
    pursuers = state.pursuers.clone()
    pursuers[:, 1, :2] = torch.tensor([0.45, 0.0], dtype=torch.float64)  # within 0.5 m of the evader at (0, 0)
    state = MultiPursuerState(pursuers, state.evader, state.steps)
    away = {role: torch.zeros(5, dtype=torch.float64) for role in game.roles}  # everybody heads along +x
    result = game.step(state, away)
    assert result.terminated.tolist() == [True] * 5 and not bool(result.truncated.any())
    assert result.state.steps.tolist() == [1] * 5


def test_the_classical_game_is_deterministic_and_batched():
    game = MultiPursuerGame(pursuers=4)
    keys = rng.learner_keys(1 << 30, 12)
    first, again = play(game, game.strategies(), keys, 2, paths=True), play(game, game.strategies(), keys, 2)
    same = dict(rtol=0.0, atol=0.0, equal_nan=True)  # the same kernels: exactly equal
    torch.testing.assert_close(first.capture_time, again.capture_time, **same)
    torch.testing.assert_close(first.capture_time[0], first.capture_time[1], **same)  # learner 1 plays as learner 0
    assert torch.equal(first.escaped, again.escaped)
    captured = first.capture_time.isfinite()
    assert not bool((captured & first.escaped).any())  # an end is a capture or an escape or the time limit
    assert int(captured[0].sum()) == 9  # 9 of the 12 starts (classical pursuers, this seed)
    alone = play(game, game.strategies(), keys[5:6], 1).capture_time
    torch.testing.assert_close(alone[0, 0], first.capture_time[0, 5], **same)
    assert first.paths.shape[-2:] == (5, 2)
    matlab = MultiPursuerGame(pursuers=3, start="matlab")
    assert play(matlab, matlab.strategies(), rng.learner_keys(0, 1), 1).capture_time.item() == pytest.approx(9.1)


def test_check_game_passes():
    check_game(MultiPursuerGame(pursuers=3), learners=3, steps=8, compile=False)


@pytest.mark.slow
@pytest.mark.parametrize("start", ["ring", "matlab"])
def test_check_game_passes_compiled(start):
    check_game(MultiPursuerGame(pursuers=3, start=start))


def test_pettingzoo_api_and_seed_tests_pass():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(MultiPursuerParallelEnv(pursuers=4), num_cycles=60)
        parallel_seed_test(lambda: MultiPursuerParallelEnv(pursuers=3, start="matlab"), num_cycles=30)


def test_the_parallel_env_plays_the_torch_games_numbers():
    env = MultiPursuerParallelEnv(pursuers=3, start="matlab")
    obs, _ = env.reset(seed=0)
    strategies = env.game.strategies()
    for _ in range(200):
        actions = {a: strategies[a](torch.as_tensor(obs[a], dtype=torch.float64)).numpy().reshape(1) for a in obs}
        obs, rewards, terminations, truncations, infos = env.step(actions)
        if not env.agents:
            break
    assert all(terminations.values()) and not any(truncations.values()) and infos["evader"]["captured"]
    assert set(rewards) == set(env.possible_agents)
    assert infos["evader"]["steps"] * 0.1 == pytest.approx(9.1, abs=0.15)  # float32 observations: within a step


def test_facl_geometric_schedules():
    cfg = FACLConfig(critic_lr_start=0.1, actor_lr_start=0.05, exploration_std=1.0, lr_decay=0.999,
                     exploration_std_decay=0.99)
    agent = FACLAgent(cfg, learners=2, keys=rng.learner_keys(0, 2), max_steer=math.pi, episodes=500)
    state = agent.begin_episode(agent.state(), torch.tensor([True, False]), torch.tensor([11, 11]))
    assert state["critic_lr"][0].item() == pytest.approx(0.1 * 0.999 ** 10, rel=1e-12)
    assert state["actor_lr"][0].item() == pytest.approx(0.05 * 0.999 ** 10, rel=1e-12)
    assert state["noise_std"].tolist() == pytest.approx([0.99 ** 10, 1.0], rel=1e-12)
    with pytest.raises(ValueError, match=r"method.lr_decay must be in"):
        FACLConfig(lr_decay=1.5)


def test_the_config_composes_and_refuses_bad_settings():
    cfg = to_config(compose(["game=multi_pursuer", "game.pursuers=5"]))
    assert cfg.method.name == "facl" and cfg.method.lr_decay == 0.999 and cfg.train.episodes == 500
    assert cfg.game.learning_roles == tuple(f"pursuer_{i}" for i in range(5))
    with pytest.raises(ValueError, match=r"game.start=matlab is the start of 3 pursuers"):
        to_config(compose(["game=multi_pursuer", "game.pursuers=4", "game.start=matlab"]))
    with pytest.raises(ValueError, match=r"game=multi_pursuer takes method=classical or one of"):
        cfg.game.check_method(DaiConfig())
    with pytest.raises(ValueError, match=r"method.symmetry=actor needs a game with a mirror symmetry"):
        to_config(compose(["game=multi_pursuer", "method=qlfis_robust"]))
    classical = to_config(compose(["game=multi_pursuer", "method=classical"]))  # FACL's tuning stays FACL's
    assert classical.method.name == "classical" and classical.train.episodes == 500


def test_the_results_have_the_capture_rates():
    short = ["learners=2", "train.episodes=1", "train.compile=false", "game.eval_starts=3", "eval.select_starts=2",
             "game.pursuers=2", "game.ring=[0.8,0.9]"]  # games of a few steps
    trainer = Trainer(to_config(compose(["game=multi_pursuer", *short])))
    trainer.train()
    results = build_results(trainer)
    rate = results["capture_rate"]
    assert set(rate) == {"classical", "learned", "learned_best"} and len(rate["learned"]) == 2
    assert results["evaluation_starts"] == 3 and results["encircles"] is False
    assert all(0.0 <= r <= 1.0 for r in [rate["classical"], *rate["learned"]])
    assert set(results["median_capture_time_s"]) == set(rate)


def test_a_facl_pursuer_rewarded_for_the_intercept_learns_it_in_the_line_of_sight_frame():
    """The learning check of the default run: 8 FACL learners on beta (7 sets), each tick a fresh ring start and one
    step (the reward scores the heading just taken: a contextual bandit, as the code's gamma = 0 makes the game),
    1,000 ticks; then four pursuers playing each learner's greedy controller capture at least as often as the
    classical ones, less 5 points, over 100 starts (untrained: 4 %), and steer within 0.3 rad of the intercept."""
    L, game = 8, MultiPursuerGame(pursuers=4, frame="line_of_sight")
    space = game.observation_space("pursuer_0")
    cfg = FACLConfig(n_mfs=7, inputs=["beta"], gamma=0.05, critic_lr_start=0.1, actor_lr_start=0.05,
                     exploration_std=0.5, lr_decay=1.0, exploration_std_decay=1.0)
    agent = FACLAgent(cfg, L, rng.learner_keys(0, L), math.pi, 1, inputs=configured_inputs(cfg, space, space.names,
                                                                                           None))
    state = agent.begin_episode(agent.state(), torch.ones(L, dtype=torch.bool), torch.ones(L, dtype=torch.int64))
    others, keys, ends = game.strategies(), rng.learner_keys(1, L), torch.ones(L, dtype=torch.bool)
    for t in range(1000):
        start = game.reset(keys, torch.full((L,), t, dtype=torch.int64))
        obs = game.observe(start)
        actions = {role: others[role](o) for role, o in obs.items()}
        actions["pursuer_0"] = agent.act(state, obs["pursuer_0"], torch.full((L,), t, dtype=torch.int64))
        result = game.step(start, actions)
        state, _ = agent.learn(state, Transition(obs["pursuer_0"], actions["pursuer_0"], result.applied["pursuer_0"],
                                                 result.reward["pursuer_0"], game.observe(result.state)["pursuer_0"],
                                                 ends, ~ends, ends))
    beta = torch.linspace(-0.75, 0.75, 31, dtype=torch.float64)  # inside the cone |beta| < asin(1/1.4)
    grid = torch.stack([torch.full_like(beta, 7.0), beta], -1)
    error = (agent.greedy(state, grid.expand(L, -1, -1)) - others["pursuer_0"](grid)).abs()
    assert bool((error.median(-1).values < 0.3).all()), error.median(-1).values
    starts = rng.learner_keys(7, 100)
    classical = play(game, others, starts, 1).capture_time.isfinite().double().mean().item()
    learned = {**others, **dict.fromkeys(game.pursuer_roles, lambda o: agent.greedy(state, o))}
    rates = play(game, learned, starts, L).capture_time.isfinite().double().mean(-1)
    assert classical == pytest.approx(0.80) and bool((rates >= classical - 0.05).all()), rates


@pytest.mark.slow
def test_learned_pursuers_capture_as_often_as_classical_ones_in_the_line_of_sight_frame():
    """The issue's target through the trainer (4 learners, 300 games, four pursuers, line-of-sight frame, 3 sets on
    the distance and 7 on beta): the median learner's final controllers capture at least as often as the classical
    pursuers, less 5 points, over 100 evaluation starts; in the definition's absolute frame none does."""
    short = ["game.pursuers=4", "learners=4", "train.episodes=300", "train.compile=false", "eval.every=0",
             "game.eval_starts=100"]
    rates = {}
    for frame, sets in (("line_of_sight", "[3,7]"), ("absolute", "[3,3,7]")):
        trainer = Trainer(to_config(compose(["game=multi_pursuer", f"game.frame={frame}", f"method.n_mfs={sets}",
                                             *short])))
        trainer.train()
        rates[frame] = build_results(trainer)["capture_rate"]
    classical = rates["line_of_sight"]["classical"]
    assert rates["absolute"]["classical"] == classical
    assert float(np.median(rates["line_of_sight"]["learned"])) >= classical - 0.05, rates
    assert max(rates["absolute"]["learned"]) < classical - 0.05, rates


def test_the_line_of_sight_frame_sees_beta_and_steers_from_the_line_of_sight():
    # The evader at the origin heading along +x, the pursuer at (10, 5): distance √125, β = atan2(5, 10) = 0.4636;
    # the classical pursuer steers asin(1.4 sin β) = 0.6764 off its line of sight atan2(-5, -10) = -2.6779.
    game = MultiPursuerGame(pursuers=1, frame="line_of_sight")
    state = MultiPursuerState(torch.tensor([[[10.0, 5.0, 0.0]]], dtype=torch.float64),
                              torch.zeros(1, 3, dtype=torch.float64), torch.zeros(1, dtype=torch.int64))
    obs = game.observe(state)["pursuer_0"]
    assert obs[0].tolist() == pytest.approx([math.sqrt(125.0), math.atan2(5, 10)], abs=1e-12)
    assert game.observation_space("pursuer_0").names == ("distance", "beta")
    relative = game.strategies()["pursuer_0"](obs)
    assert float(relative[0]) == pytest.approx(math.asin(RATIO * math.sin(math.atan2(5, 10))), abs=1e-12)
    result = game.step(state, {"pursuer_0": relative, "evader": torch.zeros(1, dtype=torch.float64)})
    heading = float(result.state.pursuers[0, 0, 2])  # the heading it took: the intercept heading
    assert heading == pytest.approx(math.atan2(-5, -10) + math.asin(RATIO * math.sin(math.atan2(5, 10))), abs=1e-12)
    assert float(result.reward["pursuer_0"][0]) == pytest.approx(1.0, abs=1e-12)  # 2 exp(0) - 1
    assert float(result.applied["pursuer_0"][0]) == pytest.approx(float(relative[0]), abs=1e-12)
    with pytest.raises(ValueError, match=r"game.frame must be one of"):
        MultiPursuerGame(frame="polar")


@pytest.mark.parametrize("shadow", [False, True])
def test_both_frames_play_the_same_classical_games(shadow):
    keys = rng.learner_keys(5, 40)
    times = []
    for frame in ("absolute", "line_of_sight"):
        game = MultiPursuerGame(pursuers=4, frame=frame)
        pursuer = ClassicalPursuer(RATIO, shadow=shadow, frame=frame)
        players = {**dict.fromkeys(game.pursuer_roles, pursuer), "evader": game.strategies()["evader"]}
        times.append(play(game, players, keys, 1).capture_time)
    torch.testing.assert_close(times[0], times[1], rtol=0.0, atol=1e-9, equal_nan=True)
    assert int(times[0].isfinite().sum()) == (40 if shadow else 31)  # shadowing four pursuers close every gap


def test_pettingzoo_api_passes_in_the_line_of_sight_frame():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(MultiPursuerParallelEnv(pursuers=3, frame="line_of_sight"), num_cycles=60)


def test_method_n_mfs_takes_one_count_per_input():
    cfg = to_config(compose(["game=multi_pursuer", "game.frame=line_of_sight", "method.n_mfs=[3,7]"]))
    trainer = Trainer(cfg)
    actor = trainer.agents["pursuer_0"].actor
    assert actor.antecedent.counts == (3, 7) and actor.consequents.shape[-2] == 21  # 3 x 7 rules
    centers = actor.antecedent.centers[0].detach()
    assert centers[0, :3].tolist() == pytest.approx([0.0, 5.0, 10.0])  # distance over [0, r_max]
    assert centers[1].tolist() == pytest.approx([math.pi * (k / 3 - 1) for k in range(7)])  # beta over [-pi, pi]
    full = to_config(compose(["game=multi_pursuer"]))  # the default: the code's 3, 3, 7 sets, 63 (+1) rules
    assert full.method.n_mfs == [3, 3, 7] and Trainer(full).agents["pursuer_1"].actor.consequents.shape[-2] == 63
    with pytest.raises(ValueError, match=r"method.n_mfs has one count per input: 3 for \['dx', 'dy', "
                                         r"'evader_heading'\] \(game.frame=absolute\), got \[3, 7\]"):
        to_config(compose(["game=multi_pursuer", "method.n_mfs=[3,7]"]))
    with pytest.raises(ValueError, match=r"method.n_mfs must be an integer in \[2, 9\] or a list of them"):
        FACLConfig(n_mfs=[3, 1])
    with pytest.raises(ValueError, match=r"one count per input is FACL's and RGFACL's"):
        to_config(compose(["game=multi_pursuer", "game.frame=line_of_sight", "method=qlfis", "method.n_mfs=[3,7]"]))


def test_per_input_sets_have_the_closed_form_gradients():
    from fuzzytorch.nn import TSK

    torch.manual_seed(0)
    tsk = TSK(3, 1, (3, 2, 4), learners=2, dtype=torch.float64)
    with torch.no_grad():
        tsk.consequents.normal_()
    x = torch.randn(2, 5, 3, dtype=torch.float64)
    y, grads = tsk.output_and_gradients(x)
    params = {k: v.detach().clone().requires_grad_(True) for k, v in tsk.named_parameters()}
    out = torch.func.functional_call(tsk, params, (x,))
    torch.testing.assert_close(y, out[..., 0].detach(), rtol=0.0, atol=1e-12)
    for name in tsk.PARAMETERS:
        want = torch.autograd.grad(out[1, 2, 0], params[name], retain_graph=True)[0][1]
        torch.testing.assert_close(grads[name][1, 2].detach(), want, rtol=0.0, atol=1e-12)
    assert grads["antecedent.centers"][..., 0, 3].abs().max() == 0  # input 0 has 3 sets: the 4th is not used
