# @package _global_
# game=cartpole, method=fql (its default): fuzzy Q-learning's defaults (chosen on this game), 300 episodes.
train:
  episodes: 300
