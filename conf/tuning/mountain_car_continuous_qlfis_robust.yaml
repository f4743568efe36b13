# @package _global_
# game=mountain_car_continuous, method=qlfis_robust (its default): no mirror symmetry (the goal is on the right),
# 5 sets per input (25 rules over position, velocity), exploration noise 0.5 (half the force's bound), gamma 0.99
# (the goal is ~100 steps away), 200 episodes.
method:
  symmetry: none
  n_mfs: 5
  exploration_std: 0.5
  gamma: 0.99
train:
  episodes: 200
