# Gymnasium's MountainCarContinuous-v0 batched in torch (fuzzytorch.games.classic.MountainCarContinuous): drive
# an underpowered car up the right hill, force in [-1, 1]; observations (position, velocity), 999 steps,
# terminated at the goal (reward 100 - 0.1 sum of force^2).  Scored by Gymnasium itself (final_returns).
defaults:
  - base_mountain_car_continuous
  - override /method@_global_.method: facl
  - _self_

name: mountain_car_continuous
