# @package _global_
# game=cartpole, method=fql (its default): fuzzy Q-learning's defaults (chosen on this game), its Q-function tied
# under CartPole's mirror (symmetry q: Q(x, a) = Q(-x, 1 - a); chosen on seeds 16-47, 32 of 32 final controllers
# at 475 against 13 of 16 on seeds 16-31 without it, README's "Other environments"), 300 episodes.
method:
  symmetry: q
train:
  episodes: 300
