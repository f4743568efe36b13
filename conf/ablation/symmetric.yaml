# @package _global_
# Ablation cell: the actor kept odd after each update, u(−δ, −δ̇) = −u(δ, δ̇) (the game's mirror symmetry).
method:
  symmetry: actor
