# @package _global_
# game=pendulum, method=qlfis_robust (its default): 5 sets per input (125 rules over cos theta, sin theta,
# theta_dot), exploration noise 0.5 N m (a quarter of the torque's bound), gamma 0.98, 500 episodes (100 k steps).
method:
  n_mfs: 5
  exploration_std: 0.5
  gamma: 0.98
train:
  episodes: 500
