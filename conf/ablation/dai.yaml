# @package _global_
# Ablation cell: Dai et al.'s 7-21-1 network critic (method=dai as configured), for the paper's ordering.
defaults:
  - override /method: dai
