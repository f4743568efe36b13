"""A run rebuilt from its checkpoint: :func:`load_trainer` (to look at a run) and :func:`load_training_state` (to
resume one), both checking the checkpoint's content against the configuration before anything runs."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from fuzzytorch.training.checkpoint import CheckpointError, check_training_state, read_checkpoint
from fuzzytorch.training.config import saved_config

if TYPE_CHECKING:
    from fuzzytorch.training.loop import Trainer


def load_trainer(checkpoint: str | os.PathLike, map_location: str = "cpu") -> Trainer:
    """The trainer of a finished (or paused) run, rebuilt from its ``last.pt`` or ``best.pt``.

    From ``best.pt`` the learned roles' actors are the best controllers seen during training.  Use it to look at a
    run: ``trainer.agents["pursuer"].actor.decision_table()``, ``trainer.evaluate(...)``, paths, figures.  A file
    that is not such a checkpoint, or whose content does not fit its configuration, raises
    :class:`~fuzzytorch.training.checkpoint.CheckpointError`.
    """
    from fuzzytorch.training.loop import Trainer

    payload = read_checkpoint(checkpoint, map_location)
    cfg = saved_config(payload, checkpoint)
    cfg.device = map_location
    trainer = Trainer(cfg)
    load_training_state(trainer, payload, checkpoint)
    best = payload.get("best_actor", {})
    if best:
        check_training_state({"best": {r: {"actor": a} for r, a in best.items()}},
                             {"best": {r: {"actor": trainer.best_actor[r]} for r in trainer.learning}},
                             trainer.E, checkpoint)
    for role, controller in best.items():
        trainer.agents[role].load_state(controller)
    return trainer


def load_training_state(trainer: Trainer, payload: dict, path: str | os.PathLike) -> None:
    """Put the training state of ``payload`` (a checkpoint of ``path``) into ``trainer``, after checking every
    tensor against the trainer's own (:func:`~fuzzytorch.training.checkpoint.check_training_state`); a state that
    does not fit raises :class:`~fuzzytorch.training.checkpoint.CheckpointError`."""
    episodes = saved_config(payload, path).train.episodes
    check_training_state(payload.get("trainer"), trainer.state_dict(), episodes, path)
    try:
        trainer.load_state_dict(payload["trainer"])
    except (KeyError, TypeError, ValueError, RuntimeError) as error:
        raise CheckpointError(path, f"its training state does not fit this run ({type(error).__name__}: "
                                    f"{str(error).splitlines()[0] if str(error) else ''})") from None
