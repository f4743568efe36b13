# @package _global_
# game=multi_pursuer, method=facl: Schwartz's multi-pursuer code's learner (there gamma = 0; FACL takes gamma in
# (0, 1], so 0.05: the reward scores the heading just taken, the next state's value counts 5 %), critic rate 0.1,
# actor rate 0.05, heading noise sigma 1, rates x0.999 and sigma x0.99 a game.
method:
  gamma: 0.05
  critic_lr_start: 0.1
  actor_lr_start: 0.05
  exploration_std: 1.0
  lr_decay: 0.999
  exploration_std_decay: 0.99
