# @package _global_
# Ablation cell: QLFIS as printed (method=qlfis with its faithful defaults), nothing changed.
