# @package _global_
# Gymnasium's MountainCarContinuous-v0 batched in torch (fuzzytorch.games.classic.MountainCarContinuous): drive
# an underpowered car up the right hill, force in [-1, 1]; observations (position, velocity), 999 steps,
# terminated at the goal (reward 100 - 0.1 sum of force^2).  Scored by Gymnasium itself (final_returns).
# Its default method, FACL, with this game's scales (any method=... keeps them unless given on the command line).
defaults:
  - /game/base_mountain_car_continuous@game
  - override /method: facl
  - _self_

game:
  name: mountain_car_continuous
method:
  exploration_std: 0.5
  gamma: 0.99
