# @package _global_
# Several pursuers against one faster evader (Awheda & Schwartz 2016; fuzzytorch.games.multi_pursuer): n pursuers
# at 1 m/s, each its own FACL learner, against an evader at 1.4 m/s that keeps its heading and flees the nearest
# pursuer within 1 m; capture within 0.5 m; 200 steps of 0.1 s.  `game.pursuers=n`, `game.start=ring|matlab`.
# Scored by capture: results.json's capture_rate and median_capture_time_s (classical and learned pursuers).
# Its default method FACL, as in Schwartz's code (its settings there: conf/tuning/multi_pursuer_facl.yaml), 500 games.
defaults:
  - /game/base_multi_pursuer@game
  - override /method: facl
  - _self_

game:
  name: multi_pursuer
train:
  episodes: 500
