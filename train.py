"""Train a fuzzy controller on a pursuit–evasion game: ``python train.py game=case1 method=qlfis learners=8``.

Thin by design: :func:`fuzzytorch.training.command.main` checks the command line (one line on stderr and exit code 2
for a bad value, an unknown key or option, a run directory that cannot hold the run, before anything is written),
Hydra composes the config and :func:`fuzzytorch.training.run_command` does the rest (with ``resume=…/last.pt``: the
checkpoint's own configuration with this command line's settings on top) in Hydra's run directory.  Exit codes: 0
done (finished or paused), 1 every learner diverged, 2 refused before anything ran (a bad value, a bad checkpoint, a
run directory in use, too little memory) or a file that could not be written, 130 stopped at once by Ctrl-C.
"""

from pathlib import Path

from fuzzytorch.training.command import main

if __name__ == "__main__":
    main(Path(__file__).resolve().parent / "conf")
