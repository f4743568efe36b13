# @package _global_
# Ablation cell: a squashed actor output u = u_max tanh(FLC(s)/u_max).
method:
  actor_output: tanh
