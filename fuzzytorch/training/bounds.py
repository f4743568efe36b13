"""The limits of a run's settings beyond each section's own ranges, with their reasons, checked at composition
(:class:`~fuzzytorch.training.config.Config`), and the budgets presets were validated at."""

from __future__ import annotations

import math

MAX_LEARNERS = 1 << 20
# train.threads, torch.set_num_threads of a run: 1 by default, as more were measured 10-100x slower at 1024+
# learners whenever another job held a core; more pays only on free cores (and more than the cores never)
MAX_THREADS = 1024
# Presets validated at one budget (train.episodes; their schedules follow it): method -> (episodes, what was measured
# there, what was measured below).  Composing one with a smaller budget logs a warning saying so.
VALIDATED_BUDGETS = {
    "qlfis_robust": (1000, "every final controller of cases 1 and 2 within 5 % of classical, 32 learners",
                     "at 200 episodes 16 of 32 learners of case 1 were within 5 % and the other 16 never captured"),
}
MAX_EXTENT = 1e4  # metres: the farthest start (training or evaluation) from the origin
MAX_LEARNING_RATE = 1e6  # already every learner diverges, visibly; far beyond, the updates overflow to inf or NaN
_LEARNING_RATE = ("beyond, a TD step overflows the float range and the learners learn nothing instead of diverging "
                  "visibly; a sane one is at most 1")
# Physical and numerical bounds of a run's settings beyond each section's own ranges, checked at composition:
# key -> (low, high, low end open, why).  Past them a float overflows (speed × time step, the distances), or the
# game or the learner means nothing (every action clipped, a step across the whole field); a method without the key
# is not concerned.
BOUNDS: dict[str, tuple[float, float, bool, str]] = {
    "game.time_step": (0.0, 1.0, True, "seconds per step; beyond 1 s the cars jump past the capture radius and "
                                       "the sampled dynamics of §6.1 (T = 0.1 s) mean nothing"),
    "game.pursuer_speed": (0.0, 1e3, True, "m/s; faster, a car crosses the whole field in one step"),
    "game.evader_speed": (0.0, 1e3, True, "m/s; faster, a car crosses the whole field in one step"),
    "game.pursuer_wheelbase": (0.0, 1e3, True, "metres"),
    "game.evader_wheelbase": (0.0, 1e3, True, "metres"),
    "game.capture_radius": (0.0, 1e3, True, "metres"),
    "game.max_steps": (1, 1e6, False, "steps per episode; the records hold one value per step"),
    "game.distance_range": (0.0, 2 * MAX_EXTENT, True, "metres, within the farthest start"),
    "train.start_extent": (0.0, MAX_EXTENT, True, "metres: the training starts' square; farther, the distances "
                                                  "lose the precision the sets need"),
    "method.exploration_std": (0.0, math.pi, True, "radians of steering noise; beyond π nearly every exploring "
                                                   "action is clipped to ±u_max and exploration stops meaning "
                                                   "anything"),
    "method.critic_lr_start": (0.0, MAX_LEARNING_RATE, False, _LEARNING_RATE),
    "method.critic_lr_end": (0.0, MAX_LEARNING_RATE, False, _LEARNING_RATE),
    "method.actor_lr_start": (0.0, MAX_LEARNING_RATE, False, _LEARNING_RATE),
    "method.actor_lr_end": (0.0, MAX_LEARNING_RATE, False, _LEARNING_RATE),
    "method.learning_rate": (0.0, 1.0, True, "Adam's step size"),
    "method.delta_range": (0.0, 2 * math.pi, True, "radians: δ lies in [-π, π)"),
    "method.delta_dot_range": (0.0, 1e3, True, "rad/s"),
    "method.initial_consequents": (-1e3, 1e3, False, "radians of steering; the game clips at ±u_max"),
    "method.initial_q": (-1e6, 1e6, False, "a return; the rewards lie in [-1, 1]"),
}
