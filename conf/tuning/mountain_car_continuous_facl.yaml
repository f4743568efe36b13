# @package _global_
# game=mountain_car_continuous, method=facl: exploration noise 0.5, gamma 0.99 (first guesses, README's table).
method:
  exploration_std: 0.5
  gamma: 0.99
