# @package _global_
# Gymnasium's Pendulum-v1 batched in torch (fuzzytorch.games.classic.Pendulum): swing up and hold with a torque
# in [-2, 2] N m; observations (cos theta, sin theta, theta_dot), 200 steps, never terminated.  Scored by
# Gymnasium itself: results.json's final_returns (100 episodes, reset(seed=10_000 + i)).
# Its default method, FACL, with this game's scales (any method=... keeps them unless given on the command line).
defaults:
  - /game/base_pendulum@game
  - override /method: facl
  - _self_

game:
  name: pendulum
method:
  exploration_std: 0.5
  gamma: 0.98
