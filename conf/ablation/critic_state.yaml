# @package _global_
# Ablation cell: a state-value critic V(δ, δ̇), 9 rules, instead of Q(δ, δ̇, a) (the existing open reading).
method:
  critic_inputs: state
