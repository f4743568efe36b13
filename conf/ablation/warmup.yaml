# @package _global_
# Ablation cell: the actor waits 5 episodes (ξ = 0) while the critic learns the initial controller's value.
method:
  actor_warmup: 5
