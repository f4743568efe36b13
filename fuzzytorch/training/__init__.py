"""Training: the episode loop over batched games and agents, evaluation, logging, checkpoints, results."""

from fuzzytorch.training.checkpoint import CheckpointError, load_trainer, read_checkpoint, resume_config
from fuzzytorch.training.config import Config, register_configs, to_config
from fuzzytorch.training.loop import AllLearnersDiverged, Trainer
from fuzzytorch.training.run import RunRefused, run

__all__ = ["AllLearnersDiverged", "CheckpointError", "Config", "RunRefused", "Trainer", "load_trainer",
           "read_checkpoint", "register_configs", "resume_config", "run", "to_config"]
