# @package _global_
# Ablation cell: the robust preset, method=qlfis_robust (conf/method/qlfis_robust.yaml).
defaults:
  - override /method: qlfis_robust
