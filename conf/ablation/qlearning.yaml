# @package _global_
# Ablation cell: "Q(λ)-learning only" (method=qlearning as configured), for the paper's ordering.
defaults:
  - override /method: qlearning
