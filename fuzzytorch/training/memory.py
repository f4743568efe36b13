"""Whether a run's learners fit this machine's memory: :func:`check_memory`, before anything is built."""

from __future__ import annotations

import os

from fuzzytorch.agents import METHODS
from fuzzytorch.training.config import Config
from fuzzytorch.training.loop import estimate_memory
from fuzzytorch.training.rundir import RunRefused


def check_memory(cfg: Config, have: int | None) -> None:
    """Refuse a learner count whose memory estimate (:func:`~fuzzytorch.training.loop.estimate_memory`) exceeds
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
