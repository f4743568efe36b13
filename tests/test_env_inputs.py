"""The Gymnasium and PettingZoo envs refuse a start on the pursuer and parameters whose observations a float32 cannot
hold, in one ValueError naming them."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import fuzzytorch.games  # noqa: F401  (registers the env)
from fuzzytorch.games.parallel import PursuitEvasionParallelEnv


@pytest.mark.parametrize("start", [(0.0, 0.0), (0.05, -0.05)])
def test_an_evader_start_within_the_capture_radius_is_refused(start):
    with pytest.raises(ValueError, match=r"within the capture radius \(0.1 m\): the game would end before it begins"):
        gymnasium.make("fuzzytorch/PursuitEvasion-v0", evader_start=start)
    env = gymnasium.make("fuzzytorch/PursuitEvasion-v0")
    with pytest.raises(ValueError, match="within the capture radius"):
        env.reset(seed=0, options={"evader_start": start})
    with pytest.raises(ValueError, match="within the capture radius"):
        PursuitEvasionParallelEnv(case=3).reset(seed=0, options={"evader_start": start})


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"pursuer_speed": 1e308}, "pursuer_speed=1e[+]308 and evader_speed=1 m/s over 60 s give distances up to inf m"),
    ({"evader_speed": 1e37}, "more than a float32 observation holds"),
])
def test_parameters_whose_observations_overflow_float32_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gymnasium.make("fuzzytorch/PursuitEvasion-v0", **kwargs)


def test_fast_but_representable_cars_observe_finite_values():
    env = gymnasium.make("fuzzytorch/PursuitEvasion-v0", pursuer_speed=1e3, evader_speed=500.0)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(np.zeros(1, dtype=np.float32))
    assert np.isfinite(obs).all() and np.isfinite(env.observation_space.high).all()
