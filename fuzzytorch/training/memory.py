"""Whether a run's learners fit this machine's memory: :func:`check_memory`, before anything is built."""

from __future__ import annotations

import dataclasses
import os

import torch

from fuzzytorch import rng
from fuzzytorch.agents import METHODS
from fuzzytorch.training.config import Config
from fuzzytorch.training.loop import build_agent
from fuzzytorch.training.rundir import RunRefused

# Copies of every agent's state that a trainer holds at its peak: the state, the last finite one, the best
# controller, an evaluation round's snapshot, the engine's packed carry (in and out), and the temporaries of a tick
# and of the greedy evaluations (measured: 0.9-1.9x the real peak of the three methods at 5000-20000 learners).
STATE_COPIES = 24
RECORD_BYTES = 5 * 8  # the four (L, E) records and an agent statistic (QLFIS: clipped ticks), 8 bytes each


def estimate_memory(cfg: Config) -> int:
    """About how many bytes a :class:`Trainer` of ``cfg`` needs: per learner, its records of every episode (twice:
    a checkpoint copies them) and :data:`STATE_COPIES` copies of its agents' state, times ``cfg.learners``."""
    one = dataclasses.replace(cfg, learners=1, log=dataclasses.replace(cfg.log, learners=[]))
    keys, dtype = rng.learner_keys(cfg.seed, 1), getattr(torch, cfg.dtype)
    game = cfg.game.protocol_game(one, dtype)
    state = sum(t.numel() * t.element_size() for role in game.roles
                for t in build_agent(one, role, game, keys, dtype).state().values())
    game_and_counters = 32 * 8
    per_learner = 2 * RECORD_BYTES * cfg.train.episodes + STATE_COPIES * state + game_and_counters
    return per_learner * cfg.learners


def check_memory(cfg: Config, have: int | None) -> None:
    """Refuse a learner count whose memory estimate (:func:`estimate_memory`) exceeds
    ``have``, the bytes available (:func:`available_memory`; None: unknown, nothing refused)."""
    method = METHODS.get(cfg.method.name)
    if method is None or (method.builder is None and cfg.method.name != "classical"):
        return  # a method without learners here (its runner keeps its own books)
    need = estimate_memory(cfg)
    if have is not None and need > have:
        gib = 2**30
        raise RunRefused(f"learners={cfg.learners} with train.episodes={cfg.train.episodes} needs about "
                         f"{need / gib:.1f} GiB ({need / cfg.learners / 1024:.0f} KiB per learner), more than the "
                         f"{have / gib:.1f} GiB available here; use fewer learners per run (several runs with "
                         f"seed=0, {cfg.learners // 2}, ... give the same learners)")


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation on this machine (``MemAvailable``), None where unknown."""
    try:
        with open("/proc/meminfo") as file:
            for line in file:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None
