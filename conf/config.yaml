# fuzzytorch: `python train.py` trains QLFIS on case 1 (one learner, seed 0, 1000 episodes).
# Override anything: `python train.py game=case2 method=qlfis learners=32 seed=0 train.episodes=500`.
# (method before game: a game's yaml may choose its own default method, e.g. game=pendulum; then a game's tuning
# of a method, conf/tuning/<game>_<method>.yaml where there is one, e.g. tuning/pendulum_facl.yaml)
defaults:
  - base_config
  - method: qlfis
  - game: case1
  - optional tuning: ${game}_${method}
  - override hydra/job_logging: stdout
  - _self_

learners: 1
seed: 0
device: cpu
dtype: float64

hydra:
  job:
    name: train  # its log: train.log
    chdir: false
  # Hydra writes nothing into the run directory but the directory: train.py writes .hydra/ (the configuration that
  # runs) and train.log once the run holds it, so a refused run never touches another run's files
  output_subdir: null
  job_logging:
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
