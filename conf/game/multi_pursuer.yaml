# @package _global_
# Several pursuers against one faster evader (Awheda & Schwartz 2016; fuzzytorch.games.multi_pursuer): n pursuers
# at 1 m/s, each its own FACL learner, against an evader at 1.4 m/s that keeps its heading and flees the nearest
# pursuer within 1 m; capture within 0.5 m; 200 steps of 0.1 s.  `game.pursuers=n`, `game.start=ring|matlab`.
# Scored by capture: results.json's capture_rate and median_capture_time_s (classical and learned pursuers).
# Its default method, FACL as in Schwartz's code (there gamma = 0; FACL takes gamma in (0, 1], so 0.05: the reward scores
# the heading just taken, the next state's value counts 5 %), critic rate
# 0.1, actor rate 0.05, heading noise sigma 1, rates x0.999 and sigma x0.99 a game, 500 games.
defaults:
  - /game/base_multi_pursuer@game
  - override /method: facl
  - _self_

game:
  name: multi_pursuer
method:
  gamma: 0.05
  critic_lr_start: 0.1
  actor_lr_start: 0.05
  exploration_std: 1.0
  lr_decay: 0.999
  exploration_std_decay: 0.99
train:
  episodes: 500
