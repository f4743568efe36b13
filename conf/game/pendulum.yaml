# @package _global_
# Gymnasium's Pendulum-v1 batched in torch (fuzzytorch.games.classic.Pendulum): swing up and hold with a torque
# in [-2, 2] N m; observations (cos theta, sin theta, theta_dot), 200 steps, never terminated.  Scored by
# Gymnasium itself: results.json's final_returns (100 episodes, reset(seed=10_000 + i)).
# Its default method, QLFIS made robust (its actor odd under the mirror theta -> -theta); the settings and budget
# this game gives a method are in conf/tuning/pendulum_<method>.yaml.
defaults:
  - /game/base_pendulum@game
  - override /method: qlfis_robust
  - _self_

game:
  name: pendulum
