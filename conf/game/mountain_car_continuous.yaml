# @package _global_
# Gymnasium's MountainCarContinuous-v0 batched in torch (fuzzytorch.games.classic.MountainCarContinuous): drive
# an underpowered car up the right hill, force in [-1, 1]; observations (position, velocity), 999 steps,
# terminated at the goal (reward 100 - 0.1 sum of force^2).  Scored by Gymnasium itself (final_returns).
# Its default method, QLFIS made robust (no mirror: the goal is on the right); the settings and budget this game
# gives a method are in conf/tuning/mountain_car_continuous_<method>.yaml.
defaults:
  - /game/base_mountain_car_continuous@game
  - override /method: qlfis_robust
  - _self_

game:
  name: mountain_car_continuous
