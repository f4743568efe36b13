# @package _global_
# game=pendulum, method=qlfis_robust (its default): 3 sets per input (27 rules over cos theta, sin theta,
# theta_dot; chosen on seeds 16-31: median final return -167.0, against the 343 rules of 7 sets' -152.6 on seeds
# 0-15 at 13x the time a learner-step: README's "Other environments"), exploration noise 1 N m (half the torque's
# bound), gamma 0.99 (a horizon of ~100 steps, 5 s: a swing-up takes 2-4 s), 1000 episodes (200 k steps).
method:
  n_mfs: 3
  exploration_std: 1.0
  gamma: 0.99
train:
  episodes: 1000
