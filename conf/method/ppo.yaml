# Stable-Baselines3 PPO (MlpPolicy, SB3's defaults) on the Gymnasium env fuzzytorch/PursuitEvasion-v0, against the
# classical opponent: what a user would pick instead of a fuzzy method. Needs `pip install -e ".[sb3]"`.
# One model per learner (seed + k), trained outside the engine, from the trainer's training starts, for
# train.episodes episodes, with the same periodic greedy selection (deterministic action: the Gaussian's mean,
# clipped to the steering limit) and the same results.json. One learning role (game.learners=pursuer or evader);
# no pause or resume.
defaults:
  - base_ppo
  - _self_

name: ppo
