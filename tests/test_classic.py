"""Classic control batched in torch: side by side with Gymnasium's own environments, and the protocol checker."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from fuzzytorch import rng
from fuzzytorch.games.checks import check_game
from fuzzytorch.games.classic import GAMES, CartPole, MountainCarContinuous, Pendulum
from fuzzytorch.games.protocol import Box, Discrete

# Gymnasium's Pendulum and CartPole compute in float64, so the state and the reward agree to float64 rounding (the
# two sides' sin/cos may differ by an ulp).  MountainCarContinuous stores its state as float32 between steps and
# computes in float32 or float64 as NumPy promotes the action: it is compared step by step from Gymnasium's own
# state, to float32 rounding (its reward, -0.1 a² and +100 at the goal, stays float64).
RTOL = 1e-12
ATOL = 1e-12
FLOAT32_RTOL = 1e-6
FLOAT32_ATOL = 1e-9


def _action(game, generator: np.random.Generator):
    """A random action, beyond the bounds of a Box (so the clipping is exercised), as a numpy value for Gymnasium
    and a tensor (1,) for the game."""
    space = game.action_space("agent")
    if isinstance(space, Discrete):
        a = int(generator.integers(space.n))
        return a, torch.tensor([a])
    low, high = space.low[0], space.high[0]
    a = generator.uniform(1.5 * low, 1.5 * high, size=(1,))  # float64, so Gymnasium's arithmetic stays float64
    return a, torch.tensor(a, dtype=torch.float64)


CASES = [
    pytest.param(Pendulum(), {}, id="pendulum"),
    pytest.param(MountainCarContinuous(), {}, id="mountain_car_continuous"),
    pytest.param(CartPole(), {}, id="cartpole"),
    pytest.param(CartPole(kinematics_integrator="semi-implicit euler"),
                 {"kinematics_integrator": "semi-implicit euler"}, id="cartpole_semi_implicit"),
    pytest.param(CartPole(sutton_barto_reward=True), {"sutton_barto_reward": True}, id="cartpole_sutton_barto"),
]


@pytest.mark.parametrize(("game", "options"), CASES)
def test_steps_like_gymnasium(game, options: dict) -> None:
    """1,000 steps side by side from Gymnasium's seeded starts with the same random actions, both reset together
    at each episode end: states and rewards to float64 rounding (MountainCarContinuous: each step from
    Gymnasium's state, to float32 rounding), the same terminations and truncations (the protocol never reports
    both; Gymnasium's TimeLimit does when the last step terminates), observations equal to float32 (Gymnasium's
    observation is float32)."""
    make_kwargs = {k: v for k, v in options.items() if k != "kinematics_integrator"}
    env = gym.make(game.gymnasium_id, disable_env_checker=True, **make_kwargs)
    if "kinematics_integrator" in options:
        env.unwrapped.kinematics_integrator = options["kinematics_integrator"]
    assert env.spec.max_episode_steps == game.max_steps
    float32_state = isinstance(game, MountainCarContinuous)
    generator = np.random.default_rng(0)
    seed = 10_000
    gym_obs = [env.reset(seed=seed)[0]]
    state = game.initial_state(torch.tensor(env.unwrapped.state, dtype=torch.float64)[None])
    ours: dict[str, list] = {"obs": [game.observe(state)["agent"]], "state": [], "reward": [], "ends": []}
    theirs: dict[str, list] = {"state": [], "reward": [], "ends": []}
    for _ in range(1000):
        action, tensor = _action(game, generator)
        obs, reward, terminated, truncated, _ = env.step(action)
        result = game.step(state, {"agent": tensor})
        ours["state"].append(game.physical(result.state))
        ours["reward"].append(result.reward["agent"])
        ours["ends"].append(torch.stack((result.terminated, result.truncated), dim=-1))
        theirs["state"].append(np.asarray(env.unwrapped.state, dtype=np.float64))
        theirs["reward"].append(float(reward))
        theirs["ends"].append((terminated, truncated and not terminated))
        ours["obs"].append(game.observe(result.state)["agent"])
        gym_obs.append(obs)
        state = result.state
        if terminated or truncated:
            seed += 1
            env.reset(seed=seed)
            state = game.initial_state(torch.tensor(env.unwrapped.state, dtype=torch.float64)[None])
        elif float32_state:
            state = game.initial_state(torch.tensor(theirs["state"][-1])[None], steps=state.steps)
    rtol, atol = (FLOAT32_RTOL, FLOAT32_ATOL) if float32_state else (RTOL, ATOL)
    torch.testing.assert_close(torch.cat(ours["state"]), torch.tensor(np.stack(theirs["state"])), rtol=rtol, atol=atol)
    torch.testing.assert_close(torch.cat(ours["reward"]), torch.tensor(theirs["reward"], dtype=torch.float64),
                               rtol=RTOL, atol=ATOL)
    ends = torch.tensor(theirs["ends"])
    assert torch.equal(torch.cat(ours["ends"]), ends)
    # Gymnasium's observation is float32: ours rounded to float32 equals it (the first one at a reset too)
    torch.testing.assert_close(torch.cat(ours["obs"]).float(), torch.from_numpy(np.stack(gym_obs)), rtol=2e-7,
                               atol=2e-7)
    terminations, truncations = (int(n) for n in ends.sum(0))
    # The comparison covers episode ends: CartPole's random episodes last ~22 steps, Pendulum's 200.
    if isinstance(game, CartPole):
        assert terminations > 20
    elif isinstance(game, Pendulum):
        assert truncations == 5
    elif isinstance(game, MountainCarContinuous):
        assert truncations == 1


def test_mountain_car_reaches_the_goal_like_gymnasium() -> None:
    """The goal's termination and its +100 (minus 0.1 a² of the unclipped action), from a state near the goal, and
    the velocity zeroed at the left wall."""
    game = MountainCarContinuous()
    env = gym.make(game.gymnasium_id, disable_env_checker=True)
    for physical, action in (([0.44, 0.05], 1.7), ([-1.19, -0.05], -0.3)):
        env.reset(seed=0)
        env.unwrapped.state = np.array(physical)
        _, reward, terminated, _, _ = env.step(np.array([action]))
        result = game.step(game.initial_state(torch.tensor([physical], dtype=torch.float64)),
                           {"agent": torch.tensor([action], dtype=torch.float64)})
        assert bool(result.terminated[0]) == terminated
        torch.testing.assert_close(result.reward["agent"][0].item(), reward, rtol=RTOL, atol=ATOL)
        torch.testing.assert_close(game.physical(result.state)[0].numpy(), env.unwrapped.state.astype(np.float64))
    assert terminated is False and result.state.velocity.item() == 0.0  # the second case: stopped at the wall
    first = game.step(game.initial_state(torch.tensor([[0.44, 0.05]], dtype=torch.float64)),
                      {"agent": torch.tensor([1.7], dtype=torch.float64)})
    assert bool(first.terminated[0]) and first.reward["agent"].item() == pytest.approx(100.0 - 0.1 * 1.7**2)
    assert first.applied["agent"].item() == 1.0


@pytest.mark.parametrize("name", list(GAMES))
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_protocol(name: str, dtype: torch.dtype) -> None:
    """Every game passes the protocol checker in float64 (traced by torch.compile(fullgraph=True)) and float32."""
    check_game(GAMES[name](dtype=dtype), compile=dtype == torch.float64)


@pytest.mark.parametrize(("game", "low", "high"), [
    (Pendulum(), (-math.pi, -1.0), (math.pi, 1.0)),
    (MountainCarContinuous(), (-0.6, 0.0), (-0.4, 0.0)),
    (CartPole(), (-0.05,) * 4, (0.05,) * 4),
])
def test_reset_distribution(game, low: tuple, high: tuple) -> None:
    """The starts are uniform on Gymnasium's reset bounds: within them, reaching near both ends, centred, and
    different for every learner and episode."""
    keys = rng.learner_keys(3, 4096)
    starts = [game.physical(game.reset(keys, torch.full((4096,), e, dtype=torch.int64))) for e in range(2)]
    low, high = torch.tensor(low, dtype=torch.float64), torch.tensor(high, dtype=torch.float64)
    x = torch.cat(starts)
    width = high - low
    assert bool(((x >= low) & (x <= high)).all())
    random = width > 0
    assert bool(((x.amin(0) - low)[random] < 0.002 * width[random]).all())
    assert bool(((high - x.amax(0))[random] < 0.002 * width[random]).all())
    # The mean of 8192 uniforms lies within 4 standard errors (width / sqrt(12 n)) of the middle.
    assert bool(((x.mean(0) - (low + high) / 2).abs() <= 4 * width / math.sqrt(12 * len(x))).all())
    assert not bool((starts[0][:, random] == starts[1][:, random]).all(1).any())
    assert len(torch.unique(starts[0][:, random][:, 0])) == 4096


def test_spaces() -> None:
    """The observation and action spaces are Gymnasium's, with finite typical ranges where its bounds are
    infinite."""
    for name, game in ((n, g()) for n, g in GAMES.items()):
        env = gym.make(game.gymnasium_id)
        obs_space, act_space = game.observation_space("agent"), game.action_space("agent")
        np.testing.assert_allclose(obs_space.low, env.observation_space.low, rtol=1e-7, err_msg=name)
        np.testing.assert_allclose(obs_space.high, env.observation_space.high, rtol=1e-7, err_msg=name)
        assert all(math.isfinite(lo) and math.isfinite(hi) for lo, hi in obs_space.ranges())
        if isinstance(act_space, Box):
            np.testing.assert_allclose(act_space.low, env.action_space.low, err_msg=name)
            np.testing.assert_allclose(act_space.high, env.action_space.high, err_msg=name)
        else:
            assert act_space.n == env.action_space.n
    assert CartPole().observation_space("agent").ranges()[2] == (-12 * 2 * math.pi / 360, 12 * 2 * math.pi / 360)


def test_initial_state_and_physical() -> None:
    """initial_state takes Gymnasium's physical state (any batch shape) and physical gives it back."""
    game = CartPole()
    physical = torch.arange(24, dtype=torch.float64).reshape(2, 3, 4) / 100
    state = game.initial_state(physical, steps=7)
    assert torch.equal(game.physical(state), physical) and torch.equal(state.steps, torch.full((2, 3), 7))
    assert game.initial_state(physical.float()).x.dtype == torch.float64
    assert CartPole(dtype="float32").initial_state(physical).x.dtype == torch.float32


def test_time_limit() -> None:
    """Truncated exactly at max_steps, never together with a termination."""
    game = CartPole(max_steps=3)
    state = game.initial_state(torch.tensor([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.25, 0.0]], dtype=torch.float64),
                               steps=2)
    result = game.step(state, {"agent": torch.tensor([1, 0])})
    assert result.truncated.tolist() == [True, False] and result.terminated.tolist() == [False, True]


@pytest.mark.parametrize(("make", "message"), [
    (lambda: Pendulum(max_steps=0), "max_steps"),
    (lambda: Pendulum(dt=-0.1), "dt"),
    (lambda: Pendulum(dtype="float16"), "dtype"),
    (lambda: MountainCarContinuous(goal_position=1.0), "goal_position"),
    (lambda: CartPole(kinematics_integrator="rk4"), "kinematics_integrator"),
    (lambda: CartPole().observation_space("pursuer"), "role"),
    (lambda: CartPole().initial_state(torch.zeros(3, 2)), "physical"),
])
def test_clear_errors(make, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        make()


def test_checker_catches_a_broken_game() -> None:
    """The checker names what a game breaks: here a reset that ignores the learner's own key."""

    class SharedStart(CartPole):
        def reset(self, keys, episode):
            return super().reset(keys[:1].expand(keys.shape), episode)  # learner 0's start for everybody

    with pytest.raises(AssertionError, match="alone"):
        check_game(SharedStart(), compile=False)


def test_pendulums_mirror_flips_sin_theta_and_theta_dot() -> None:
    """Pendulum-v1 is symmetric under θ → −θ (``mirrored``: sin θ and θ̇ flip, cos θ stays) with the torque
    negated: the mirrored game steps to the mirrored state with the same reward, so ``method.symmetry=actor`` may
    make the actor odd."""
    game = Pendulum()
    state = game.reset(rng.learner_keys(0, 64), torch.zeros(64, dtype=torch.int64))
    mirror = game.initial_state(-game.physical(state))
    torque = torch.linspace(-2.5, 2.5, 64, dtype=torch.float64)
    ahead, mirrored = game.step(state, {"agent": torque}), game.step(mirror, {"agent": -torque})
    flip = torch.tensor([-1.0 if m else 1.0 for m in game.mirrored()], dtype=torch.float64)
    assert game.mirrored() == (False, True, True)
    torch.testing.assert_close(game.observe(mirrored.state)["agent"], game.observe(ahead.state)["agent"] * flip,
                               rtol=RTOL, atol=ATOL)
    torch.testing.assert_close(mirrored.reward["agent"], ahead.reward["agent"], rtol=RTOL, atol=ATOL)


def test_cartpoles_mirror_flips_every_observation_and_the_push() -> None:
    """CartPole-v1 is symmetric under x → −x (``mirrored``: all four observations flip) with the push reversed
    (left ↔ right): from the mirrored state the mirrored action steps, for 200 steps, to the mirrored state with the
    same reward and the same terminations, so ``fql``'s ``symmetry=q`` may tie Q(x, a) to Q(−x, 1 − a)."""
    game = CartPole()
    state = game.reset(rng.learner_keys(0, 64), torch.zeros(64, dtype=torch.int64))
    mirror = game.initial_state(-game.physical(state))
    assert game.mirrored() == (True, True, True, True)
    for step in range(200):
        action = (rng.uniform(rng.learner_keys(1, 64), 0, torch.full((64,), step), torch.float64) < 0.5).long()
        ahead, mirrored = game.step(state, {"agent": action}), game.step(mirror, {"agent": 1 - action})
        torch.testing.assert_close(game.observe(mirrored.state)["agent"], -game.observe(ahead.state)["agent"],
                                   rtol=0, atol=1e-12)
        assert torch.equal(mirrored.reward["agent"], ahead.reward["agent"])
        assert torch.equal(mirrored.terminated, ahead.terminated) and torch.equal(mirrored.truncated, ahead.truncated)
        state, mirror = ahead.state, mirrored.state
