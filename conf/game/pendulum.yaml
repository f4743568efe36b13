# Gymnasium's Pendulum-v1 batched in torch (fuzzytorch.games.classic.Pendulum): swing up and hold with a torque
# in [-2, 2] N m; observations (cos theta, sin theta, theta_dot), 200 steps, never terminated.  Scored by
# Gymnasium itself: results.json's final_returns (100 episodes, reset(seed=10_000 + i)).  Its default method:
defaults:
  - base_pendulum
  - override /method@_global_.method: facl
  - _self_

name: pendulum
