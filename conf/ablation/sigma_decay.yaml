# @package _global_
# Ablation cell: Dai et al.'s exploration schedule, σ_n / i for episode i (§6.3), instead of a constant σ_n.
method:
  exploration_decay: inverse_episode
