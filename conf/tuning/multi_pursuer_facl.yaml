# @package _global_
# game=multi_pursuer, method=facl: Schwartz's multi-pursuer code's learner (there gamma = 0; FACL takes gamma in
# (0, 1], so 0.05: the reward scores the heading just taken, the next state's value counts 5 %), critic rate 0.1,
# actor rate 0.05, heading noise sigma 1, rates x0.999 and sigma x0.99 a game; its sets: 3 on dx, 3 on dy, 7 on the
# evader's heading (63 rules; the code drops one).  game.frame=line_of_sight has two inputs (distance, beta): give
# two counts, e.g. method.n_mfs=[3,7] (3 on the distance, 7 on the angle).
method:
  gamma: 0.05
  critic_lr_start: 0.1
  actor_lr_start: 0.05
  exploration_std: 1.0
  lr_decay: 0.999
  exploration_std_decay: 0.99
  n_mfs: [3, 3, 7]
