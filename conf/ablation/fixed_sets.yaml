# @package _global_
# Ablation cell: only the consequents are tuned; the sets stay at their initial centres and widths.
method:
  tune_inputs: false
