# @package _global_
# Ablation cell: the continuous-time capture test (closest approach within a step), in training and evaluation.
game:
  capture: swept
