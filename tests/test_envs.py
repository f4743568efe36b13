"""The Gymnasium and PettingZoo adapters of the pursuit-evasion game."""

import importlib
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test

import fuzzytorch.games
from fuzzytorch import paper
from fuzzytorch.games import ENV_ID, PursuitEvasionEnv, PursuitEvasionParallelEnv


def classical_action(obs: np.ndarray, limit: float) -> np.ndarray:
    """The classical strategy of case 1 for either player: steer by the LOS error, clipped."""
    return np.clip(obs[:1], -limit, limit).astype(np.float32)


@pytest.mark.parametrize("player", ["pursuer", "evader"])
@pytest.mark.parametrize("case", [1, 2, 3])
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_check_env_passes_without_warnings(case, player, render_mode):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(ENV_ID, case=case, player=player, render_mode=render_mode)
        check_env(env.unwrapped)
        env.close()


def test_reimport_does_not_register_twice():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        importlib.reload(fuzzytorch.games)
    assert ENV_ID in gym.registry


def test_the_env_reproduces_table_ii_with_the_classical_learner():
    times = []
    for start in paper.EVALUATION_STARTS[1]:
        env = gym.make(ENV_ID, case=1, player="pursuer", evader_start=start)
        obs, info = env.reset(seed=0)
        assert info["evader_start"] == start
        assert obs[1] == 0.0  # the LOS rate is 0 at the first step
        for _ in range(600):
            obs, reward, terminated, truncated, info = env.step(classical_action(obs, 0.5))
            assert env.observation_space.contains(obs)
            assert -1.0 <= reward <= 1.0
            if terminated or truncated:
                break
        assert terminated and not truncated
        times.append(info["capture_time"])
    assert times == list(paper.CAPTURE_TIMES[1]["classical"].values())


def test_the_evader_env_plays_against_the_classical_pursuer():
    env = PursuitEvasionEnv(case=1, player="evader")
    obs, _ = env.reset(options={"evader_start": (2.0, 4.0)})
    total = 0.0
    for _ in range(600):
        obs, reward, terminated, _, info = env.step(classical_action(obs, 1.0))
        total += reward
        if terminated:
            break
    assert info["capture_time"] == 4.5
    # The evader's rewards sum to (D_end - D_0) / ((Vp + Ve) T), eq. (37) negated.
    assert total == pytest.approx((info["distance"] - np.hypot(2.0, 4.0)) / 0.3, rel=1e-5)


def test_time_limit_truncates():
    env = PursuitEvasionEnv(max_steps=20, evader_start=(-7.0, -7.0))
    env.reset(seed=1)
    for step in range(1, 21):
        _, _, terminated, truncated, info = env.step(np.zeros(1, dtype=np.float32))
        assert not terminated
        assert truncated == (step == 20)
    assert "capture_time" not in info


def test_seeding_draws_reproducible_starts_outside_the_disc():
    env = PursuitEvasionEnv(arena=10.0, min_start_distance=2.0)
    starts = [env.reset(seed=s)[1]["evader_start"] for s in range(50)]
    again = [env.reset(seed=s)[1]["evader_start"] for s in range(50)]
    assert starts == again
    points = np.array(starts)
    assert len(set(starts)) == 50
    assert np.all(np.abs(points) <= 10.0) and np.all(np.hypot(points[:, 0], points[:, 1]) > 2.0)
    unseeded = [env.reset()[1]["evader_start"] for _ in range(5)]
    assert len(set(unseeded)) == 5


def test_spaces_are_finite_and_documented():
    env = PursuitEvasionEnv(case=2, player="evader")
    assert env.action_space.shape == (1,)
    assert env.action_space.low[0] == -1.0 and env.action_space.high[0] == 1.0
    low, high = env.observation_space.low, env.observation_space.high
    assert np.all(np.isfinite(low)) and np.all(np.isfinite(high))
    assert high[1] == pytest.approx(2 * np.pi / 0.1)
    assert high[2] == pytest.approx(10.0 * np.sqrt(2.0) + 3.0 * 60.0)
    far = PursuitEvasionEnv(evader_start=(30.0, 40.0))
    assert far.observation_space.high[2] == pytest.approx(50.0 + 180.0)


def test_actions_are_clipped_and_reported():
    env = PursuitEvasionEnv(player="pursuer", evader_start=(3.0, 4.0))
    env.reset()
    *_, info = env.step(np.array([3.0], dtype=np.float32))
    assert info["steering"] == pytest.approx(0.5)
    assert info["opponent_steering"] == pytest.approx(np.arctan2(4.0, 3.0))  # the evader's LOS error, < 1


def test_render_draws_both_paths():
    env = PursuitEvasionEnv(render_mode="rgb_array", evader_start=(2.0, 4.0))
    obs, _ = env.reset()
    first = env.render()
    for _ in range(10):
        obs, *_ = env.step(classical_action(obs, 0.5))
    frame = env.render()
    assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8
    red = (frame[..., 0] > 200) & (frame[..., 1] < 100)
    blue = (frame[..., 2] > 200) & (frame[..., 0] < 100)
    assert red.sum() > 0 and blue.sum() > 0
    assert not np.array_equal(first, frame)
    assert PursuitEvasionEnv().render() is None


BAD_KWARGS = [
    ({"case": 4}, "case"),
    ({"render_mode": "ansi"}, "render_mode"),
    ({"evader_start": (1.0, 2.0, 3.0)}, "evader_start"),
    ({"evader_start": (np.nan, 2.0)}, "evader_start"),
    ({"arena": -1.0}, "arena"),
    ({"min_start_distance": 20.0}, "min_start_distance"),
    ({"evader_speedd": 1.0}, "unknown game parameter"),
    ({"max_steps": 0}, "max_steps"),
    ({"pursuer_max_steer": 2.0}, "pursuer_max_steer"),
]


@pytest.mark.parametrize(("kwargs", "match"), [*BAD_KWARGS, ({"player": "referee"}, "player")])
def test_bad_kwargs_raise(kwargs, match):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gym.make warns about an undeclared render mode before we raise
        with pytest.raises(ValueError, match=match):
            gym.make(ENV_ID, **kwargs)
    with pytest.raises(ValueError, match=match):
        PursuitEvasionEnv(**kwargs)


@pytest.mark.parametrize(("kwargs", "match"), BAD_KWARGS)
def test_bad_kwargs_raise_in_the_parallel_env(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PursuitEvasionParallelEnv(**kwargs)


def test_bad_actions_raise():
    env = PursuitEvasionEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="one finite steering angle"):
        env.step(np.zeros(2, dtype=np.float32))
    with pytest.raises(ValueError, match="one finite steering angle"):
        env.step(np.array([np.nan], dtype=np.float32))


@pytest.mark.parametrize("case", [1, 2, 3])
def test_parallel_api_and_seed_tests_pass(case):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(PursuitEvasionParallelEnv(case=case), num_cycles=1000)
        parallel_seed_test(lambda: PursuitEvasionParallelEnv(case=case))


def test_parallel_env_plays_the_two_classical_players():
    env = PursuitEvasionParallelEnv(case=3, evader_start=(-6.0, 7.0))
    assert env.observation_space("pursuer_0") is env.observation_space("pursuer_0")
    assert env.action_space("evader_0").high[0] == 1.0 and env.action_space("pursuer_0").high[0] == 0.5
    obs, infos = env.reset(seed=3)
    assert env.agents == ["pursuer_0", "evader_0"] and set(infos) == set(env.agents)
    for _ in range(600):
        actions = {
            "pursuer_0": classical_action(obs["pursuer_0"], 0.5),
            "evader_0": classical_action(obs["evader_0"], 1.0),
        }
        obs, rewards, terminations, truncations, infos = env.step(actions)
        assert rewards["pursuer_0"] == -rewards["evader_0"]
        if terminations["pursuer_0"]:
            break
    table_ii = paper.CAPTURE_TIMES[1]["classical"][-6.0, 7.0]  # case 3's game is case 1's
    assert infos["evader_0"]["capture_time"] == infos["pursuer_0"]["capture_time"] == table_ii
    assert terminations == {"pursuer_0": True, "evader_0": True}
    assert truncations == {"pursuer_0": False, "evader_0": False}
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step(actions)
    env.reset()
    with pytest.raises(ValueError, match="missing action"):
        env.step({"pursuer_0": np.zeros(1, dtype=np.float32)})


@pytest.mark.parametrize("max_steps", [600, 20])  # ends by capture, and by the time limit
def test_a_step_after_the_game_ended_raises(max_steps):
    env = PursuitEvasionEnv(case=1, evader_start=(2.0, 4.0), max_steps=max_steps)
    with pytest.raises(gym.error.ResetNeeded, match="call reset"):
        env.step(np.zeros(1, dtype=np.float32))  # before the first reset
    obs, _ = env.reset()
    for _ in range(max_steps):
        obs, _, terminated, truncated, _ = env.step(classical_action(obs, 0.5))
        if terminated or truncated:
            break
    assert terminated if max_steps == 600 else truncated
    with pytest.raises(gym.error.ResetNeeded, match="the game has ended"):
        env.step(classical_action(obs, 0.5))
    env.reset()
    env.step(classical_action(obs, 0.5))  # a new game steps again


def test_the_reported_distance_is_never_clipped():
    env = PursuitEvasionEnv(arena=60.0)
    _, info = env.reset(options={"evader_start": (30.0, 40.0)})
    assert info["distance"] == 50.0
    *_, info = env.step(np.zeros(1, dtype=np.float32))
    assert 49.0 < info["distance"] < 50.0
    with pytest.raises(ValueError, match=r"is 1e\+09 m from the pursuer, farther than this env's observation space "
                                         r"covers \(84.85 m"):
        env.reset(options={"evader_start": (1e9, 0.0)})
    far = PursuitEvasionEnv(evader_start=(1e9, 0.0))  # made for it: the space covers it
    _, info = far.reset()
    assert info["distance"] == 1e9 and far.observation_space.contains(far.reset()[0])


def test_the_parallel_env_reports_the_true_distance_too():
    env = PursuitEvasionParallelEnv(case=3, arena=60.0)
    _, infos = env.reset(options={"evader_start": (30.0, 40.0)})
    assert infos["pursuer_0"]["distance"] == 50.0
    with pytest.raises(ValueError, match="farther than this env's observation space covers"):
        env.reset(options={"evader_start": (1e9, 0.0)})
