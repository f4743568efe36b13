# @package _global_
# Ablation cell: the 60 s time limit treated as terminal (no bootstrap from Q(s', a') at truncation).
method:
  bootstrap_on_truncation: false
