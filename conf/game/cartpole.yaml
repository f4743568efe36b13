# @package _global_
# Gymnasium's CartPole-v1 batched in torch (fuzzytorch.games.classic.CartPole): keep a pole upright on a cart by
# pushing it left or right (two discrete actions); observations (x, x_dot, theta, theta_dot), a reward of 1 a step,
# terminated when the pole falls past 12 degrees or the cart leaves the track, 500 steps.  Scored by Gymnasium
# itself: results.json's final_returns (100 episodes, reset(seed=10_000 + i)); Gymnasium's threshold is 475.
# Its default method, fuzzy Q-learning (5 sets per input, 625 rules; its defaults were chosen on this game); its
# budget is in conf/tuning/cartpole_fql.yaml.
defaults:
  - /game/base_cartpole@game
  - override /method: fql
  - _self_

game:
  name: cartpole
