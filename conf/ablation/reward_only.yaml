# @package _global_
# Ablation cell: (a probe, not a method) the actor's error is the reward r alone: eq. (31) without the critic's terms.
method:
  actor_signal: reward
