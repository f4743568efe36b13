# @package _global_
# Ablation cell: critic_state and fixed_sets together.
method:
  critic_inputs: state
  tune_inputs: false
