# Stable-Baselines3 SAC (MlpPolicy, SB3's defaults: 256-256 networks, one gradient step per environment step) on
# the Gymnasium env fuzzytorch/PursuitEvasion-v0, against the classical opponent. Needs `pip install -e ".[sb3]"`.
# One model per learner (seed + k), trained outside the engine, from the trainer's training starts, for
# train.episodes episodes, with the same periodic greedy selection (deterministic action: u_max tanh(mean)) and the
# same results.json. One learning role (game.learners=pursuer or evader); no pause or resume.
# SAC costs ~20x PPO per environment step on a CPU (its gradient step): the README gives the measured speed and the
# reduced budget (train.episodes) that fits a 16-seed comparison.
defaults:
  - base_sac
  - _self_

name: sac
