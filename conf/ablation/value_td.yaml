# @package _global_
# Ablation cell: the actor's error is the TD error of the controller's value, r + γQ(s', FLC(s')) − Q(s, FLC(s)).
method:
  actor_signal: value_td_error
