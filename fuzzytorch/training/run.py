"""``run(cfg, out_dir)``: train, log to TensorBoard, checkpoint, evaluate and write ``results.json``.

``train.py`` composes the Hydra config and calls :func:`run_command`; tests call :func:`run` directly.  Before
anything is built, :func:`run` checks the checkpoint it resumes (read once), the memory the learners need
(:mod:`~fuzzytorch.training.memory`) and the run directory (:mod:`~fuzzytorch.training.rundir`: one run per
directory); each refusal is a one-line :class:`RunRefused` (or
:class:`~fuzzytorch.training.checkpoint.CheckpointError`).  Every method takes this one path, a method with its own
runner (Stable-Baselines3) too.  ``results.json`` (:mod:`~fuzzytorch.training.results`) says how the run ended.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import logging
import os
import re
import shlex
import signal
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import torch

from fuzzytorch._io import write_text
from fuzzytorch.agents import METHODS
from fuzzytorch.training.checkpoint import CheckpointError, checkpoint_payload, read_checkpoint, save_checkpoint
from fuzzytorch.training.config import Config, check_resumable, command_line_overrides, resume_config, to_config
from fuzzytorch.training.loop import AllLearnersDiverged, Trainer, TrainingInterrupted
from fuzzytorch.training.memory import available_memory, check_memory
from fuzzytorch.training.progress import progress_reporter
from fuzzytorch.training.restore import load_training_state
from fuzzytorch.training.results import STATUSES, build_results, summary_table
from fuzzytorch.training.rundir import LOCK_FILE, RUN_FILES, RunRefused, claim_run_directory
from fuzzytorch.training.tensorboard import TensorBoardLogger

__all__ = ["LOCK_FILE", "RUN_FILES", "STATUSES", "RunRefused", "build_results", "resume_command", "run",
           "run_command", "summary_table"]

log = logging.getLogger("fuzzytorch")


def run(cfg: Any, out_dir: str | os.PathLike, payload: dict | None = None,
        on_start: Callable[[Config, Path], None] | None = None) -> dict:
    """Train (unless ``method=classical``), evaluate and write everything into ``out_dir``.

    With ``cfg.resume`` the run continues that checkpoint (build its configuration with
    :func:`~fuzzytorch.training.config.resume_config`); ``out_dir`` may be the checkpoint's own directory, so that
    its TensorBoard curves go on in one piece.  ``payload``: the checkpoint's content, if it was read already.
    ``on_start(cfg, out)`` is called once the directory is held and the run is built, before it trains (``train.py``
    writes its record of the run there).  Returns the content of ``results.json``; raises
    :class:`~fuzzytorch.training.loop.AllLearnersDiverged` (after writing everything) when every learner diverged,
    and :class:`~fuzzytorch.training.loop.TrainingInterrupted` (after writing the checkpoint and results) on a
    second Ctrl-C.
    """
    cfg = to_config(cfg)
    method = METHODS[cfg.method.name]
    if cfg.resume:
        payload = payload if payload is not None else read_checkpoint(cfg.resume, map_location=cfg.device)
        check_resumable(payload, cfg, cfg.resume)
    check_memory(cfg, available_memory())
    out = Path(out_dir)
    with claim_run_directory(out, cfg.resume):
        if method.runner is not None:  # a method that trains outside the engine (Stable-Baselines3)
            runner = _runner(method.runner, cfg)
            if on_start is not None:
                on_start(cfg, out)
            results = runner(cfg, out)
            _say_where(out)
            return results
        if cfg.method.name == "classical":  # nothing learns: nothing to compile, nor a line deciding it
            cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, compile=False))
        torch.set_num_threads(cfg.train.threads)
        trainer = Trainer(cfg)
        if payload is not None:
            load_training_state(trainer, payload, cfg.resume)
        if on_start is not None:
            on_start(cfg, out)
        if payload is not None:
            log.info("resumed from %s at episode %d of %d", cfg.resume, trainer.completed_episodes(),
                     cfg.train.episodes)
            before = payload.get("engine")
            if before is not None and before != trainer.engine_name:
                log.warning("%s was played by the %s engine, this part runs %s (train.compile=%s): the run goes on to "
                            "float rounding, not bit for bit as one run", cfg.resume, before, trainer.engine_name,
                            str(cfg.train.compile).lower())
        return _train_and_report(trainer, out)


def _runner(runner: Callable[[Config, Path], dict] | str, cfg: Config) -> Callable[[Config, Path], dict]:
    """A method's runner: a function, or ``"module:function"`` imported now (its extra may not be installed)."""
    if callable(runner):
        return runner
    module, _, name = runner.partition(":")
    try:
        return getattr(importlib.import_module(module), name)
    except ModuleNotFoundError as error:
        if error.name is None or not error.name.startswith("stable_baselines3"):
            raise
        raise ModuleNotFoundError(f"method={cfg.method.name} needs Stable-Baselines3: pip install -e \".[sb3]\"",
                                  name=error.name) from error


def run_command(cfg: Any, out_dir: str | os.PathLike,
                on_start: Callable[[Config, Path], None] | None = None) -> int:
    """What ``train.py`` does with Hydra's composed ``cfg``: validate it (or, with ``resume=``, build the
    checkpoint's own configuration with this command line's settings on top), :func:`run` it, and turn every
    refusal into one log line.  Returns the exit code: 0 done (finished or paused), 1 every learner diverged,
    2 refused before anything ran (or a file could not be written), 130 stopped at once."""
    payload = None
    try:  # a bad value or a bad checkpoint fails here, in one line that names it
        if cfg.resume:
            payload = read_checkpoint(cfg.resume)
            config = resume_config(cfg.resume, command_line_overrides(cfg), payload=payload)
        else:
            config = to_config(cfg)
    except CheckpointError as error:
        log.error("cannot resume: %s%s", error, _restart_hint(error))
        return 2
    except ValueError as error:
        log.error("invalid configuration: %s", error)
        return 2
    try:
        run(config, out_dir, payload=payload, on_start=on_start)
    except CheckpointError as error:
        log.error("cannot resume: %s", error)
        return 2
    except RunRefused as error:
        log.error("refused: %s", error)
        return 2
    except OSError as error:  # a full disk, a planted link: the last checkpoint written stays whole
        log.error("cannot write the run's files: %s%s", error, _last_checkpoint(out_dir))
        return 2
    except AllLearnersDiverged as error:  # checkpoints and results are written; say why, without a traceback
        log.error("%s", error)
        return 1
    except TrainingInterrupted:  # the checkpoint and results are written, the command to continue printed
        return 130
    except KeyboardInterrupt:
        if (Path(out_dir) / "last.pt").is_file():
            log.error("stopped at once; %s is the last checkpoint, whole (written before the stop): continue with "
                      "%s", Path(out_dir).resolve() / "last.pt", resume_command(out_dir))
        else:
            log.error("stopped at once, before the first checkpoint: nothing to resume; start the run again (its "
                      "directory %s is free)", Path(out_dir).resolve())
        return 130
    return 0


def _last_checkpoint(out_dir: str | os.PathLike) -> str:
    last = Path(out_dir) / "last.pt"
    return f"; {last} is whole (continue with {resume_command(out_dir)})" if last.is_file() else ""


def _restart_hint(error: CheckpointError) -> str:
    """For a resume whose checkpoint was never written (a run stopped before its first one): what to do."""
    path = Path(error.path)
    if error.problem != "no such file" or path.name != "last.pt" or not path.parent.is_dir():
        return ""
    return (f" (the run in {path.parent} stopped before its first checkpoint: there is nothing to resume; start it "
            f"again there with its own settings and hydra.run.dir={hydra_value(str(path.parent.resolve()))}, "
            f"which a run with no checkpoint leaves free)")


def _train_and_report(trainer: Trainer, out: Path) -> dict:
    cfg = trainer.cfg
    logger = TensorBoardLogger(out / "tensorboard", trainer)
    trainer.callbacks.append(logger)
    trainer.callbacks.append(_Checkpointer(out, cfg.train.checkpoint_every))
    progress = progress_reporter(cfg, trainer)
    if progress is not None:
        trainer.callbacks.append(progress)
    error: AllLearnersDiverged | TrainingInterrupted | None = None
    try:
        if trainer.learning:
            with _graceful_interrupt(trainer):
                trainer.train()
    except (AllLearnersDiverged, TrainingInterrupted) as exc:  # the trainer's state is whole: checkpoint it
        error = exc
    finally:  # a bare KeyboardInterrupt (a third Ctrl-C) writes nothing more: the last checkpoint stays intact
        if progress is not None:
            progress.close()
    save_checkpoint(out / "last.pt", checkpoint_payload(trainer))
    if trainer.learning and cfg.eval.every > 0:  # without periodic evaluation there is no best controller
        save_checkpoint(out / "best.pt", checkpoint_payload(trainer, best=True))
    status = "interrupted" if isinstance(error, TrainingInterrupted) else trainer.status()
    results = build_results(trainer, status)
    write_text(out / "results.json", json.dumps(results, indent=1))
    if status != "interrupted":
        logger.finish(trainer, results)
    logger.close()
    print(summary_table(results, cfg))
    if status in ("paused", "interrupted"):
        print(f"{status} after {results['completed_episodes']} of {cfg.train.episodes} episodes; continue this run "
              f"in its directory with:\n  {resume_command(out)}")
    _say_where(out)
    if error is not None:
        raise error
    return results


def _say_where(out: Path) -> None:
    names = [n for n in RUN_FILES if (out / n).exists()]
    print(f"files ({', '.join(names)}) in {out.resolve()}")


_HYDRA_PLAIN = re.compile(r"[\w./:+@%~-]+")  # characters Hydra's override lexer takes unquoted


def hydra_value(value: str) -> str:
    """``value`` as Hydra's override lexer reads it back: plain, or single-quoted with its quotes escaped (a path
    with spaces, ``(``, ``;`` or ``'``)."""
    if _HYDRA_PLAIN.fullmatch(value):
        return value
    escaped = re.sub(r"(\\*)'", lambda m: m.group(1) * 2 + "\\'", value)
    escaped = re.sub(r"(\\+)$", lambda m: m.group(1) * 2, escaped)
    return f"'{escaped}'"


def resume_command(out: str | os.PathLike) -> str:
    """The ``train.py`` command that continues the run of directory ``out`` there (one TensorBoard curve), quoted
    for the shell and for Hydra (a directory with spaces, ``(``, ``;`` or ``'`` in its name too)."""
    out = Path(out).resolve()
    checkpoint = out / "last.pt"
    return (f"python train.py {shlex.quote('resume=' + hydra_value(str(checkpoint)))} "
            f"{shlex.quote('hydra.run.dir=' + hydra_value(str(out)))}")


class _Checkpointer:
    def __init__(self, out: Path, every: int) -> None:
        self.out, self.every = out, every

    def __call__(self, trainer: Trainer, episode: int) -> None:
        if episode % self.every == 0:
            save_checkpoint(self.out / "last.pt", checkpoint_payload(trainer))


@contextmanager
def _graceful_interrupt(trainer: Trainer) -> Iterator[None]:
    """Ctrl-C or SIGTERM (a scheduler's stop): every learner finishes its current episode, then the run checkpoints
    and writes its results (status "paused").  A second one stops after the current chunk of ticks, mid-episode,
    with a checkpoint that resumes exactly (status "interrupted"); a third stops at once and writes nothing more."""

    def handler(signum: int, frame: Any) -> None:
        name = signal.Signals(signum).name
        if trainer.abort_requested:
            raise KeyboardInterrupt
        if trainer.stop_requested:
            log.warning("%s again: stopping after the current ticks (once more to stop at once, with no checkpoint)",
                        name)
            trainer.abort_requested = True
            return
        log.warning("%s: finishing the current episodes, then writing the checkpoint (again to stop sooner)", name)
        trainer.stop_requested = True

    signals = (signal.SIGINT, signal.SIGTERM)
    try:
        previous = {s: signal.signal(s, handler) for s in signals}
    except ValueError:  # not the main thread (e.g. some launchers): no graceful interrupt
        yield
        return
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
