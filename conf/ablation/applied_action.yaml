# @package _global_
# Ablation cell: u_c in the actor's (u_c − u)/σ_n is the applied (clipped) action.
method:
  actor_action: applied
