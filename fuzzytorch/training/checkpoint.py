"""Checkpoints (``last.pt``, ``best.pt``): what they hold, how they are written and read, and what may resume.

- **Content**: a dict of tensors and plain Python values (dicts, lists, strings, numbers, booleans, None) only,
  tagged ``"format": FORMAT`` and ``"version": VERSION``.  So ``torch.load(weights_only=True)`` reads it, and
  refuses a file that asks to build any other Python object (a crafted pickle): nothing in a checkpoint runs.
- **Writing** (:func:`save_checkpoint`): into a temporary file of a unique name beside the target, flushed to disk,
  then renamed over it (``os.replace``, atomic).  A reader, a crash or a ``kill -9`` at any moment sees the old
  checkpoint or the new one, never half of one, and two writers never share a temporary file.
- **Reading** (:func:`read_checkpoint`): a missing, empty, truncated, foreign, crafted or older file raises
  :class:`CheckpointError`, one line that names the file and what is wrong.
- **Resuming** (:func:`resume_config`, :func:`check_resumable`): a checkpoint continues its own run, with its own
  configuration; only the settings in :data:`RESUMABLE` may change (the budget may grow).
"""

from __future__ import annotations

import copy
import dataclasses
import os
import pickle
import re
import tempfile
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from fuzzytorch.training.config import Config, config_from_dict, game_schema, to_config

if TYPE_CHECKING:
    from fuzzytorch.training.loop import Trainer

FORMAT = "fuzzytorch.checkpoint"
VERSION = 1
# The settings a resumed run may change; every other one is part of what the learners learned.  train.episodes may
# only grow; the learning-rate schedule keeps its length (train.schedule_episodes) so that a grown run continues as
# the same run would have.
RESUMABLE = ("train.episodes", "train.stop_after", "train.checkpoint_every", "train.progress", "train.chunk",
             "train.compile", "eval.positions", "log.*", "device", "resume")
_ZIP_MAGIC = b"PK\x03\x04"  # torch.save writes a zip archive


class CheckpointError(ValueError):
    """A checkpoint that cannot be used, or cannot resume this run: ``"<file>: <what is wrong>"``, one line."""

    def __init__(self, path: str | os.PathLike, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path, self.problem = str(path), problem


# ---------------------------------------------------------------------------------------------- writing
def save_checkpoint(path: str | os.PathLike, payload: dict) -> None:
    """Write ``payload`` to ``path`` atomically, through a uniquely named temporary file in the same directory."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as file:
            torch.save(payload, file)
            file.flush()
            os.fsync(file.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def checkpoint_payload(trainer: Trainer, best: bool = False) -> dict:
    """What ``last.pt`` (``best=False``) or ``best.pt`` holds: the configuration and the whole training state; in
    ``best.pt`` also each learner's best controller, by role."""
    state = trainer.state_dict()
    payload = {"format": FORMAT, "version": VERSION, "kind": "best" if best else "last",
               "config": dataclasses.asdict(trainer.cfg), "trainer": state}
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
    try:
        config_from_dict(payload["config"])
    except (KeyError, TypeError, ValueError) as error:
        raise CheckpointError(path, f"holds a configuration this version cannot use ({error})") from None
    return payload


def load_trainer(checkpoint: str | os.PathLike, map_location: str = "cpu") -> Trainer:
    """The trainer of a finished (or paused) run, rebuilt from its ``last.pt`` or ``best.pt``.

    From ``best.pt`` the learned roles' actors are the best controllers seen during training.  Use it to look at a
    run: ``trainer.agents["pursuer"].actor.decision_table()``, ``trainer.evaluate(...)``, paths, figures.  A file
    that is not such a checkpoint raises :class:`CheckpointError`.
    """
    from fuzzytorch.training.loop import Trainer

    payload = read_checkpoint(checkpoint, map_location)
    cfg = config_from_dict(payload["config"])
    cfg.device = map_location
    trainer = Trainer(cfg)
    load_training_state(trainer, payload, checkpoint)
    for role, controller in payload.get("best_actor", {}).items():
        trainer.agents[role].load_state(controller)
    return trainer


def load_training_state(trainer: Trainer, payload: dict, path: str | os.PathLike) -> None:
    """Put the training state of ``payload`` (a checkpoint of ``path``) into ``trainer``; a state that does not
    fit it raises :class:`CheckpointError`."""
    try:
        trainer.load_state_dict(payload["trainer"])
    except (KeyError, TypeError, ValueError, RuntimeError) as error:
        raise CheckpointError(path, f"its training state does not fit this run ({type(error).__name__}: "
                                    f"{str(error).splitlines()[0] if str(error) else ''})") from None


def completed_episodes(payload: dict) -> int:
    """Episodes that every learner of the checkpoint still training (not diverged) had finished."""
    counters = payload["trainer"]["counters"]
    alive = ~counters["frozen"]
    done = counters["episode"] - 1
    return int(done[alive].min()) if bool(alive.any()) else int(done.min())


# ---------------------------------------------------------------------------------------------- resuming
def _flat(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flat(value, name + "."))
        else:
            out[name] = value
    return out


def _resumable(key: str) -> bool:
    return any(key == k or (k.endswith(".*") and key.startswith(k[:-1])) for k in RESUMABLE)


def schedule_length(cfg: Config) -> int:
    """The "Max. Episodes" of eqs. (38)–(39): ``train.schedule_episodes``, or ``train.episodes`` when unset."""
    return cfg.train.schedule_episodes or cfg.train.episodes


def check_resumable(payload: dict, cfg: Config, path: str | os.PathLike) -> None:
    """Refuse, naming the setting, a configuration that the checkpoint in ``payload`` cannot continue.

    Allowed: the settings in :data:`RESUMABLE`, with ``train.episodes`` at least the checkpoint's and
    ``train.stop_after`` beyond the episodes already played; the learning-rate schedule must keep its length.
    """
    if payload.get("kind") == "best":
        raise CheckpointError(path, "is a best.pt (each learner's best controller, to look at); resume from the "
                                    "run's last.pt")
    saved_cfg = config_from_dict(payload["config"])
    saved, current = _flat(dataclasses.asdict(saved_cfg)), _flat(dataclasses.asdict(cfg))
    changed = [k for k in sorted(saved.keys() | current.keys())
               if not _resumable(k) and k != "train.schedule_episodes" and saved.get(k) != current.get(k)]
    if changed:
        differences = ", ".join(f"{k}={saved.get(k)!r} there, {current.get(k)!r} here" for k in changed)
        raise CheckpointError(path, f"cannot resume a run with other settings: {differences}. A checkpoint "
                                    f"continues its own run; only {', '.join(RESUMABLE)} may change")
    if cfg.train.episodes < saved_cfg.train.episodes:
        raise CheckpointError(path, f"train.episodes={cfg.train.episodes} is below the checkpoint's "
                                    f"{saved_cfg.train.episodes}: a budget can grow on resume, not shrink")
    if schedule_length(cfg) != schedule_length(saved_cfg):
        raise CheckpointError(path, f"train.schedule_episodes: the checkpoint's learning rates (eqs. (38)-(39)) "
                                    f"decrease over {schedule_length(saved_cfg)} episodes, this run's over "
                                    f"{schedule_length(cfg)}; pass train.schedule_episodes="
                                    f"{schedule_length(saved_cfg)} to grow the budget (train.py's resume= does)")
    done = completed_episodes(payload)
    if cfg.train.stop_after is not None and cfg.train.stop_after <= done:
        raise CheckpointError(path, f"train.stop_after={cfg.train.stop_after}, but the checkpoint has played "
                                    f"{done} episodes already; give a later stop or none")


def resume_config(checkpoint: str | os.PathLike, overrides: Mapping[str, Any] | None = None) -> Config:
    """The configuration that continues the run of ``checkpoint``: its own, with ``overrides`` on top.

    ``overrides`` maps dotted keys to values (``{"train.episodes": 2000}``); ``"game"`` and ``"method"`` map to a
    config group's name, which must be the checkpoint's.  The checkpoint's pause (``train.stop_after``) is not
    carried over, and its learning-rate schedule keeps its length when the budget grows
    (``train.schedule_episodes``), so the resumed run is the run that a larger budget would have given.  Raises
    :class:`CheckpointError` for a bad file or a change :func:`check_resumable` refuses.

    Examples::

        cfg = resume_config("outputs/2026-01-01/12-00-00/last.pt", {"train.episodes": 2000})
        run(cfg, "outputs/2026-01-01/12-00-00")
    """
    from omegaconf import OmegaConf

    from fuzzytorch.agents import METHODS

    payload = read_checkpoint(checkpoint)
    data = copy.deepcopy(payload["config"])
    data["train"]["schedule_episodes"] = data["train"]["schedule_episodes"] or data["train"]["episodes"]
    data["train"]["stop_after"] = None
    data["resume"] = str(checkpoint)
    conf = OmegaConf.structured(Config)
    conf.method = OmegaConf.structured(METHODS[data["method"]["name"]].schema)
    conf.game = OmegaConf.structured(game_schema(data["game"].get("name")))
    conf = OmegaConf.merge(conf, data)
    for key, value in (overrides or {}).items():
        if key in ("game", "method"):
            if value != data[key]["name"]:
                raise CheckpointError(checkpoint, f"is a checkpoint of {key}={data[key]['name']}, not "
                                                  f"{key}={value}; a checkpoint continues its own run")
        elif key != "resume":
            OmegaConf.update(conf, key, value, merge=False)
    cfg = to_config(conf)
    check_resumable(payload, cfg, checkpoint)
    return cfg
