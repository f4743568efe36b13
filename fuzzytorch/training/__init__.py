"""Training: the episode loop over batched games and agents, evaluation, logging, checkpoints, results."""

from fuzzytorch.training.checkpoint import CheckpointError, read_checkpoint
from fuzzytorch.training.config import Config, register_configs, resume_config, to_config
from fuzzytorch.training.loop import AllLearnersDiverged, Trainer, TrainingInterrupted
from fuzzytorch.training.restore import load_trainer
from fuzzytorch.training.run import RunRefused, run, run_command

__all__ = ["AllLearnersDiverged", "CheckpointError", "Config", "RunRefused", "Trainer", "TrainingInterrupted",
           "load_trainer", "read_checkpoint", "register_configs", "resume_config", "run", "run_command", "to_config"]
