# @package _global_
# game=pendulum, method=facl: exploration noise 0.5 N m, gamma 0.98 (first guesses, README's table).
method:
  exploration_std: 0.5
  gamma: 0.98
