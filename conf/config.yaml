# fuzzytorch: `python train.py` trains QLFIS on case 1 (one learner, seed 0, 1000 episodes).
# Override anything: `python train.py game=case2 method=qlfis learners=32 seed=0 train.episodes=500`.
# (method before game: a game's yaml may choose its own default method, e.g. game=pendulum)
defaults:
  - base_config
  - method: qlfis
  - game: case1
  - _self_

learners: 1
seed: 0
device: cpu
dtype: float64

hydra:
  job:
    chdir: false
