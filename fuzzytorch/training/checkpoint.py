"""Checkpoints (``last.pt``, ``best.pt``): what they hold, how they are written and read, and what may resume.

- **Content**: a dict of tensors and plain Python values (dicts, lists, strings, numbers, booleans, None) only,
  tagged ``"format": FORMAT`` and ``"version": VERSION``.  So ``torch.load(weights_only=True)`` reads it, and
  refuses a file that asks to build any other Python object (a crafted pickle): nothing in a checkpoint runs.
- **Writing** (:func:`save_checkpoint`): into a temporary file of a unique name beside the target, flushed to disk,
  then renamed over it (``os.replace``, atomic).  A reader, a crash or a ``kill -9`` at any moment sees the old
  checkpoint or the new one, never half of one, and two writers never share a temporary file.
- **Reading** (:func:`read_checkpoint`): a missing, empty, truncated, foreign, crafted or older file raises
  :class:`CheckpointError`, one line that names the file and what is wrong.
- **Content checks** (:func:`check_training_state`): every tensor's dtype, shape and finiteness against the
  configuration of the run it resumes, before anything runs.

What may resume with which settings is the configuration's business (:mod:`fuzzytorch.training.config`).
"""

from __future__ import annotations

import dataclasses
import os
import pickle
import re
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from fuzzytorch._io import write_with

if TYPE_CHECKING:
    from fuzzytorch.training.loop import Trainer

FORMAT = "fuzzytorch.checkpoint"
VERSION = 1
_ZIP_MAGIC = b"PK\x03\x04"  # torch.save writes a zip archive


class CheckpointError(ValueError):
    """A checkpoint that cannot be used, or cannot resume this run: ``"<file>: <what is wrong>"``, one line."""

    def __init__(self, path: str | os.PathLike, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path, self.problem = str(path), problem


# ---------------------------------------------------------------------------------------------- writing
def save_checkpoint(path: str | os.PathLike, payload: dict) -> None:
    """Write ``payload`` to ``path`` atomically, through a uniquely named temporary file in the same directory
    (:func:`fuzzytorch._io.write_with`: never through a planted link)."""
    write_with(path, lambda file: torch.save(payload, file))


def checkpoint_payload(trainer: Trainer, best: bool = False) -> dict:
    """What ``last.pt`` (``best=False``) or ``best.pt`` holds: the configuration, the whole training state and the
    engine that played it (``"compiled"`` or ``"eager"``); in ``best.pt`` also each learner's best controller, by
    role."""
    state = trainer.state_dict()
    payload = {"format": FORMAT, "version": VERSION, "kind": "best" if best else "last",
               "config": dataclasses.asdict(trainer.cfg), "trainer": state, "engine": trainer.engine_name}
    if best:
        payload["best_actor"] = {role: state["best"][role]["actor"] for role in trainer.learning}
    return payload


# ---------------------------------------------------------------------------------------------- reading
def read_checkpoint(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> dict:
    """The content of a checkpoint, after checking that it is one this version wrote; else :class:`CheckpointError`.

    Only tensors and plain Python values are loaded (``weights_only=True``), so a file crafted to run code is refused
    before anything in it runs.
    """
    path = Path(path)
    if not path.exists():
        raise CheckpointError(path, "no such file")
    if path.is_dir():
        raise CheckpointError(path, "is a directory; give the checkpoint file in it (last.pt)")
    if not path.is_file():
        raise CheckpointError(path, "is not a regular file (a FIFO, a socket or a device), not a checkpoint")
    try:
        with path.open("rb") as file:
            head = file.read(len(_ZIP_MAGIC))
    except OSError as error:
        raise CheckpointError(path, f"cannot be read ({error.strerror or error})") from None
    if not head:
        raise CheckpointError(path, "is empty (0 bytes), not a checkpoint")
    if head != _ZIP_MAGIC:
        raise CheckpointError(path, f"is not a checkpoint: not a file torch.save wrote (it starts with {head!r})")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            payload = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as error:
        blocked = re.search(r"GLOBAL ([\w.]+)", str(error))
        what = f" ({blocked.group(1)})" if blocked else ""
        raise CheckpointError(path, f"refused: it asks to build Python objects{what}, which a checkpoint never "
                                    "holds (only tensors and plain values): a crafted or foreign file; nothing in "
                                    "it was run") from None
    except (RuntimeError, EOFError, OSError, ValueError) as error:
        first = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise CheckpointError(path, f"is truncated or damaged ({first})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        if isinstance(payload, dict) and {"config", "trainer"} <= set(payload):
            raise CheckpointError(path, "was written by an older fuzzytorch (no format version); this version "
                                        f"reads format {VERSION} only")
        raise CheckpointError(path, "is a torch file but not a fuzzytorch checkpoint")
    if payload.get("version") != VERSION:
        raise CheckpointError(path, f"has format version {payload.get('version')!r}; this fuzzytorch reads "
                                    f"version {VERSION}")
    if not isinstance(payload.get("config"), dict) or not isinstance(payload.get("trainer"), dict):
        raise CheckpointError(path, "is damaged: it holds no configuration or no training state")
    return payload


def completed_episodes(payload: dict, path: str | os.PathLike = "checkpoint") -> int:
    """Episodes that every learner of the checkpoint still training (not diverged) had finished; counters that do
    not fit together raise :class:`CheckpointError`."""
    try:
        counters = payload["trainer"]["counters"]
        alive = ~counters["frozen"]
        done = counters["episode"] - 1
        return int(done[alive].min()) if bool(alive.any()) else int(done.min())
    except (KeyError, TypeError, IndexError, RuntimeError) as error:
        raise CheckpointError(path, f"is damaged: its counters do not fit together ({type(error).__name__}: "
                                    f"{str(error).splitlines()[0] if str(error) else ''})") from None


# ---------------------------------------------------------------------------------------------- the content
# Tensors whose values are structure (rule tables, learner keys): they must equal what the configuration builds.
_STRUCTURE = ("rule_index", "input_index", "keys")
# Tensors of nonzero values (Gaussian widths: a learned width may change sign, never reach 0; not their eligibility
# traces) and of values >= 0 (learning rates, noise, counts).
_NONZERO = ("sigmas",)
_NON_NEGATIVE = ("_lr", "noise_std", "alpha", "epsilon", "steps", "lengths")
def _tensors(tree: Any, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    if isinstance(tree, dict):
        for key, value in tree.items():
            out.update(_tensors(value, f"{prefix}{key}."))
    elif isinstance(tree, torch.Tensor):
        out[prefix[:-1]] = tree
    return out


def _by_design(name: str) -> bool:
    """Float tensors that hold NaN or inf by design: the records of episodes not played yet, the best scores not
    set yet, the evaluation rounds in flight."""
    parts = name.split(".")
    return (name.startswith(("records.", "pending")) or (parts[0] == "best" and parts[-1] == "score"))


def check_training_state(state: Any, template: dict, episodes: int, path: str | os.PathLike) -> None:
    """Refuse, in one line naming the tensor, a checkpoint's training state that does not fit the run it resumes.

    ``template`` is the state a fresh trainer of the run's configuration holds (``Trainer.state_dict()``); every
    tensor of it must be in ``state`` with its dtype and shape (the per-episode records: ``episodes`` columns, the
    checkpoint's budget), structural tensors (rule tables, learner keys) equal, the learners' parameters and games
    finite, Gaussian widths nonzero, learning rates and counters non-negative, and the episode counters in
    ``[1, episodes + 1]``.  Raises :class:`CheckpointError`.
    """
    if not isinstance(state, dict):
        raise CheckpointError(path, "holds no training state")
    found = _tensors(state)
    for name, expected in _tensors(template).items():
        if name.startswith(("pending", "records.watched", "records.agent_stats", "rng.torch")):
            continue  # their shape follows the run's history
        value = found.get(name)
        if value is None:
            raise CheckpointError(path, f"is damaged: its training state lacks the tensor {name}")
        shape = tuple(expected.shape)
        if name.startswith("records."):
            shape = (shape[0], episodes, *shape[2:])
        if value.dtype != expected.dtype or tuple(value.shape) != shape:
            raise CheckpointError(path, f"is damaged or of another run: {name} is {value.dtype} of shape "
                                        f"{list(value.shape)}, this run's is {expected.dtype} of shape {list(shape)}")
        leaf = name.rsplit(".", 1)[-1]
        if leaf in _STRUCTURE and not torch.equal(value.cpu(), expected.cpu()):
            raise CheckpointError(path, f"is damaged or of another run: {name} differs from what this run's "
                                        "configuration builds")
        if value.is_floating_point() and not _by_design(name) and not bool(torch.isfinite(value).all()):
            raise CheckpointError(path, f"is damaged: {name} holds NaN or infinite values")
        if leaf in _NONZERO and "trace" not in name and not bool((value != 0).all()):
            raise CheckpointError(path, f"is damaged: {name} (Gaussian widths) must be nonzero, holds 0")
        if leaf.endswith(_NON_NEGATIVE) and value.dtype != torch.bool and not bool((value >= 0).all()):
            raise CheckpointError(path, f"is damaged: {name} must be >= 0, holds {float(value.min()):g}")
    episode = found.get("counters.episode")
    if episode is not None and not bool(((episode >= 1) & (episode <= episodes + 1)).all()):
        raise CheckpointError(path, f"is damaged: counters.episode must lie in [1, {episodes + 1}] (the episode "
                                    f"being played), holds {episode.tolist()[:8]}")


