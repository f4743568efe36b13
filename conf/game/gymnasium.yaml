# Any Gymnasium env by its id, through gymnasium.vector (one env per learner, eager: slower than the torch games),
# e.g. `python train.py game=gymnasium game.id=Pendulum-v1 method=facl`.  The observations are named obs_0,
# obs_1, ... with the env's bounds (method.ranges={obs_2: [-4, 4]} narrows a set's span).
defaults:
  - base_gymnasium
  - _self_

name: gymnasium
id: Acrobot-v1
