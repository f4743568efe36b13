"""Train a fuzzy controller on a pursuit–evasion game: ``python train.py game=case1 method=qlfis learners=8``.

Thin by design: Hydra composes the config and :func:`fuzzytorch.training.run_command` does the rest (with
``resume=…/last.pt``: the checkpoint's own configuration with this command line's settings on top) in Hydra's run
directory.  Exit codes: 0 done (finished or paused), 1 every learner diverged, 2 refused before anything ran (a
bad value, a bad checkpoint, a run directory in use, too little memory), 130 stopped at once by Ctrl-C.
"""

import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from fuzzytorch.training import register_configs, run_command

register_configs()


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg: DictConfig) -> None:
    code = run_command(cfg, HydraConfig.get().runtime.output_dir)
    if code:
        sys.exit(code)


if __name__ == "__main__":
    main()
