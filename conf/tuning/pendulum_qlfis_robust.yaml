# @package _global_
# game=pendulum, method=qlfis_robust (its default): 7 sets per input (343 rules over cos theta, sin theta,
# theta_dot: sin theta's sets 1/3 apart, fine enough for the gain that holds the pendulum up), exploration noise
# 1 N m (half the torque's bound), gamma 0.99 (a horizon of ~100 steps, 5 s: a swing-up takes 2-4 s),
# 1000 episodes (200 k steps).
method:
  n_mfs: 7
  exploration_std: 1.0
  gamma: 0.99
train:
  episodes: 1000
