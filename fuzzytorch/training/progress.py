"""How a run shows its progress: a tqdm bar on a terminal, else a log line every few episodes.

Both leave the compile out: the bar starts at the first episode end (so the engine's compile line, logged before,
stands on its own line), and the time left is estimated from the training time without the compile.
"""

from __future__ import annotations

import logging
import sys
import time

import numpy as np

from fuzzytorch.training.config import Config
from fuzzytorch.training.loop import Trainer

log = logging.getLogger("fuzzytorch")


def _window(trainer: Trainer, episode: int, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Captured (0/1), capture times and returns of the last ``size`` episodes up to ``episode``, over the learners
    still training."""
    alive = ~trainer.frozen.cpu().numpy()
    stats = [trainer.episode_stats(i) for i in range(max(1, episode - size + 1), episode + 1)]
    return tuple(np.concatenate([s[key][alive] for s in stats]) for key in ("captured", "capture_time", "return"))


def _scored_by_return(trainer: Trainer) -> bool:
    """A game without capture times (Gymnasium's and the like): its progress is the episodic return."""
    return not hasattr(trainer.game, "time_step")


class ProgressBar:
    """A tqdm bar (stderr is a terminal): capture rate and mean capture time over the last 50 episodes (on a game
    without capture times, the mean episodic return).  It appears
    at the first episode end, after the compile: its line is never shared with the compile's log line, and its rate
    (so its time left) leaves the compile out."""

    def __init__(self, cfg: Config, trainer: Trainer) -> None:
        self.cfg, self.bar = cfg, None

    def __call__(self, trainer: Trainer, episode: int) -> None:
        if self.bar is None:
            from tqdm import tqdm

            cfg = self.cfg
            self.bar = tqdm(total=cfg.train.episodes, initial=episode - 1, unit="episode",
                            desc=f"{cfg.game.name} {cfg.method.name} ×{cfg.learners}")
        captured, times, returns = _window(trainer, episode, 50)
        if _scored_by_return(trainer):
            self.bar.set_postfix(episodic_return=f"{np.nanmean(returns):.1f}", refresh=False)
        else:
            self.bar.set_postfix(capture_rate=f"{np.nanmean(captured):.2f}",
                                 capture_time=f"{np.nanmean(times):.1f}s" if np.isfinite(times).any() else "-",
                                 refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class ProgressLog:
    """Stderr not a terminal (nohup, a log file, SLURM, CI): instead of the bar, a log line every ``every``
    episodes with the capture rate and median capture time over those episodes (on a game without capture times,
    the median episodic return), steps per second of learning and
    the time left."""

    def __init__(self, trainer: Trainer, every: int) -> None:
        self.every = every
        self.first = trainer.completed_episodes()
        self.target = trainer.cfg.train.stop_after or trainer.E
        self.started = time.perf_counter()
        self.compiled = trainer.compile_time  # the compile (before and during training) is not training time

    def __call__(self, trainer: Trainer, episode: int) -> None:
        if episode % self.every and episode != self.target:
            return
        captured, times, returns = _window(trainer, episode, self.every)
        times = times[np.isfinite(times)]
        if _scored_by_return(trainer):
            returns = returns[np.isfinite(returns)]
            seen = f"median return {np.median(returns):.1f}" if returns.size else "median return -"
        else:
            median = f"{np.median(times):.1f} s" if times.size else "-"
            seen = (f"capture rate {float(np.nanmean(captured)) if captured.size else 0.0:.2f}, median capture time "
                    f"{median}")
        sps = trainer.total_steps() / trainer.learning_time if trainer.learning_time > 0 else 0.0
        elapsed = time.perf_counter() - self.started - (trainer.compile_time - self.compiled)
        left = elapsed / max(episode - self.first, 1) * max(self.target - episode, 0)
        log.info("episode %d/%d: %s (last %d episodes, all learners); %.0f steps/s; %s left", episode, trainer.E,
                 seen, min(self.every, episode), sps, _duration(left))

    def close(self) -> None:
        pass


def _duration(seconds: float) -> str:
    seconds = round(seconds)
    if seconds < 60:
        return f"{seconds} s"
    minutes, seconds = divmod(seconds, 60)
    if minutes < 60:
        return f"{minutes} min {seconds:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


def progress_reporter(cfg: Config, trainer: Trainer) -> ProgressBar | ProgressLog | None:
    """The bar (stderr a terminal), the log lines (not a terminal) or nothing (``train.progress=false``, or
    nothing learns), as a trainer callback with a ``close()``."""
    if not cfg.train.progress or not trainer.learning:
        return None
    if sys.stderr.isatty():
        return ProgressBar(cfg, trainer)
    target = cfg.train.stop_after or cfg.train.episodes
    return ProgressLog(trainer, cfg.log.progress_every or max(1, target // 20))
