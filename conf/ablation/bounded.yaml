# @package _global_
# Ablation cell: the actor's consequents clipped to the steering limit ±u_max after each update.
method:
  bound_consequents: true
