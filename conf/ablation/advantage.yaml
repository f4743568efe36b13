# @package _global_
# Ablation cell: the actor's error is the critic's advantage Q(s, a) − Q(s, FLC(s)) instead of Δ.
method:
  actor_signal: advantage
