"""Train a fuzzy controller on a pursuit–evasion game: ``python train.py game=case1 method=qlfis learners=8``.

Thin by design: compose the Hydra config (or, with ``resume=…/last.pt``, the checkpoint's own with this command
line's settings on top), validate it, and call :func:`fuzzytorch.training.run` with Hydra's run directory.
Everything else lives in the library.  Exit codes: 0 done (finished or paused), 1 every learner diverged, 2 refused
before anything ran (a bad value, a bad checkpoint, a run directory in use), 130 stopped at once by a second Ctrl-C.
"""

import logging
import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from fuzzytorch.training import (
    AllLearnersDiverged,
    CheckpointError,
    RunRefused,
    register_configs,
    resume_config,
    run,
    to_config,
)
from fuzzytorch.training.config import command_line_overrides

register_configs()
log = logging.getLogger("fuzzytorch")


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg: DictConfig) -> None:
    try:  # a bad value or a bad checkpoint fails here, in one line that names it
        config = resume_config(cfg.resume, command_line_overrides(cfg)) if cfg.resume else to_config(cfg)
    except CheckpointError as error:
        log.error("cannot resume: %s", error)
        sys.exit(2)
    except ValueError as error:
        log.error("invalid configuration: %s", error)
        sys.exit(2)
    try:
        run(config, HydraConfig.get().runtime.output_dir)
    except CheckpointError as error:
        log.error("cannot resume: %s", error)
        sys.exit(2)
    except RunRefused as error:
        log.error("refused: %s", error)
        sys.exit(2)
    except AllLearnersDiverged as error:  # checkpoints and results are written; say why, without a traceback
        log.error("%s", error)
        sys.exit(1)
    except KeyboardInterrupt:
        log.error("stopped at once; the checkpoint is written (the command to continue is above)")
        sys.exit(130)


if __name__ == "__main__":
    main()
