"""``run(cfg, out_dir)``: train, log to TensorBoard, checkpoint, evaluate and write ``results.json``.

``train.py`` composes the Hydra config and calls :func:`run`; tests call it directly.  Before anything is built,
:func:`run` reads and checks the checkpoint it resumes (:mod:`fuzzytorch.training.checkpoint`), the memory the
learners need and the run directory (one run per directory); each refusal is a one-line :class:`RunRefused` (or
:class:`~fuzzytorch.training.checkpoint.CheckpointError`).  ``results.json`` says how the run ended
(:data:`STATUSES`).
"""

from __future__ import annotations

import json
import logging
import os
import shlex
import signal
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch

from fuzzytorch import paper
from fuzzytorch.agents import METHODS
from fuzzytorch.training.checkpoint import (
    CheckpointError,
    check_resumable,
    checkpoint_payload,
    load_training_state,
    read_checkpoint,
    resume_config,
    save_checkpoint,
)
from fuzzytorch.training.config import Config, command_line_overrides, to_config
from fuzzytorch.training.loop import AllLearnersDiverged, Trainer, TrainingInterrupted, estimate_memory
from fuzzytorch.training.stats import format_times
from fuzzytorch.training.tensorboard import TensorBoardLogger

log = logging.getLogger("fuzzytorch")

# How a run ended, as results.json's "status" says: every learner played its episodes; stopped at episode ends
# (train.stop_after, Ctrl-C, SIGTERM) and resumable; stopped mid-episode (a second Ctrl-C), resumable exactly but
# not evaluated; every learner diverged.
STATUSES = ("finished", "paused", "interrupted", "diverged")
# What a run writes into its directory (Hydra's own .hydra/ and train.log are not the run's).
RUN_FILES = ("results.json", "last.pt", "best.pt", "tensorboard")
LOCK_FILE = ".fuzzytorch.lock"


class RunRefused(ValueError):
    """A run refused before anything was built (its directory holds another run, or is in use; its learners need
    more memory than there is).  The message is one line that says why and what to do."""


def run(cfg: Any, out_dir: str | os.PathLike) -> dict:
    """Train (unless ``method=classical``), evaluate and write everything into ``out_dir``.

    With ``cfg.resume`` the run continues that checkpoint (build its configuration with
    :func:`~fuzzytorch.training.checkpoint.resume_config`); ``out_dir`` may be the checkpoint's own directory, so
    that its TensorBoard curves go on in one piece.  Returns the content of ``results.json``; raises
    :class:`~fuzzytorch.training.loop.AllLearnersDiverged` (after writing everything) when every learner diverged,
    and :class:`~fuzzytorch.training.loop.TrainingInterrupted` (after writing the checkpoint and results) on a
    second Ctrl-C.
    """
    cfg = to_config(cfg)
    runner = METHODS[cfg.method.name].runner
    if runner is not None:  # a method that trains outside the engine (Stable-Baselines3)
        return runner(cfg, Path(out_dir))
    payload = None
    if cfg.resume:
        payload = read_checkpoint(cfg.resume, map_location=cfg.device)
        check_resumable(payload, cfg, cfg.resume)
    check_memory(cfg)
    out = Path(out_dir)
    with claim_run_directory(out, cfg):
        torch.set_num_threads(1 if cfg.learners < 256 else max(1, torch.get_num_threads()))
        trainer = Trainer(cfg)
        if payload is not None:
            load_training_state(trainer, payload, cfg.resume)
            log.info("resumed from %s at episode %d of %d", cfg.resume, trainer.completed_episodes(),
                     cfg.train.episodes)
        return _train_and_report(trainer, out)


def run_command(cfg: Any, out_dir: str | os.PathLike) -> int:
    """What ``train.py`` does with Hydra's composed ``cfg``: validate it (or, with ``resume=``, build the
    checkpoint's own configuration with this command line's settings on top), :func:`run` it, and turn every
    refusal into one log line.  Returns the exit code: 0 done (finished or paused), 1 every learner diverged,
    2 refused before anything ran, 130 stopped at once."""
    try:  # a bad value or a bad checkpoint fails here, in one line that names it
        config = resume_config(cfg.resume, command_line_overrides(cfg)) if cfg.resume else to_config(cfg)
    except CheckpointError as error:
        log.error("cannot resume: %s", error)
        return 2
    except ValueError as error:
        log.error("invalid configuration: %s", error)
        return 2
    try:
        run(config, out_dir)
    except CheckpointError as error:
        log.error("cannot resume: %s", error)
        return 2
    except RunRefused as error:
        log.error("refused: %s", error)
        return 2
    except AllLearnersDiverged as error:  # checkpoints and results are written; say why, without a traceback
        log.error("%s", error)
        return 1
    except TrainingInterrupted:  # the checkpoint and results are written, the command to continue printed
        return 130
    except KeyboardInterrupt:
        log.error("stopped at once; the last checkpoint written before is whole: %s", resume_command(out_dir))
        return 130
    return 0


def _train_and_report(trainer: Trainer, out: Path) -> dict:
    cfg = trainer.cfg
    logger = TensorBoardLogger(out / "tensorboard", trainer)
    trainer.callbacks.append(logger)
    trainer.callbacks.append(_Checkpointer(out, cfg.train.checkpoint_every))
    progress = _progress(cfg, trainer)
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
    write_atomically(out / "results.json", json.dumps(results, indent=1))
    if status != "interrupted":
        logger.finish(trainer, results)
    logger.close()
    print(summary_table(results, cfg))
    if status in ("paused", "interrupted"):
        print(f"{status} after {results['completed_episodes']} of {cfg.train.episodes} episodes; continue this run "
              f"in its directory with:\n  {resume_command(out)}")
    if error is not None:
        raise error
    return results


def write_atomically(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a uniquely named temporary file: a reader never sees half of it."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as file:
            file.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def resume_command(out: str | os.PathLike) -> str:
    """The ``train.py`` command that continues the run of directory ``out`` there (one TensorBoard curve)."""
    out = Path(out).resolve()
    checkpoint = out / "last.pt"
    return f"python train.py {shlex.quote(f'resume={checkpoint}')} {shlex.quote(f'hydra.run.dir={out}')}"


def check_memory(cfg: Config) -> None:
    """Refuse a learner count whose memory estimate (:func:`~fuzzytorch.training.loop.estimate_memory`) exceeds
    what the machine has available."""
    need, have = estimate_memory(cfg), available_memory()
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


@contextmanager
def claim_run_directory(out: Path, cfg: Config) -> Iterator[None]:
    """Hold ``out`` for this run: refuse a directory another run is writing to (a lock, released when the process
    ends, however it ends) or one that holds another run's files (:data:`RUN_FILES`); the run a checkpoint of
    ``out`` resumes may continue there."""
    out.mkdir(parents=True, exist_ok=True)
    lock = (out / LOCK_FILE).open("a+")
    try:
        import fcntl
    except ImportError:  # no POSIX locks (Windows): only the check for another run's files
        fcntl = None
    try:
        if fcntl is not None:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                lock.seek(0)
                holder = lock.read().strip() or "another process"
                raise RunRefused(f"{out} is in use by another run ({holder}); a run directory holds one run: "
                                 "give this one its own (hydra.run.dir=...)") from None
            lock.seek(0)
            lock.truncate()
            lock.write(f"pid {os.getpid()} since {time.strftime('%Y-%m-%d %H:%M:%S')}")
            lock.flush()
        own = cfg.resume is not None and Path(cfg.resume).resolve() == (out / "last.pt").resolve()
        found = [name for name in RUN_FILES if (out / name).exists()]
        if found and not own:
            raise RunRefused(f"{out} already holds another run ({', '.join(found)}); a run directory holds one run: "
                             f"give this one its own (hydra.run.dir=...), or continue that one with "
                             f"resume={out / 'last.pt'}")
        yield
    finally:
        lock.close()  # releases the lock


class _Checkpointer:
    def __init__(self, out: Path, every: int) -> None:
        self.out, self.every = out, every

    def __call__(self, trainer: Trainer, episode: int) -> None:
        if episode % self.every == 0:
            save_checkpoint(self.out / "last.pt", checkpoint_payload(trainer))


def _window(trainer: Trainer, episode: int, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Captured (0/1) and capture times of the last ``size`` episodes up to ``episode``, over the learners still
    training."""
    alive = ~trainer.frozen.cpu().numpy()
    stats = [trainer.episode_stats(i) for i in range(max(1, episode - size + 1), episode + 1)]
    return (np.concatenate([s["captured"][alive] for s in stats]),
            np.concatenate([s["capture_time"][alive] for s in stats]))


class _ProgressBar:
    """A tqdm bar (stderr is a terminal): capture rate and mean capture time over the last 50 episodes."""

    def __init__(self, cfg: Config, trainer: Trainer) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=cfg.train.episodes, initial=trainer.completed_episodes(), unit="episode",
                        desc=f"{cfg.game.name} {cfg.method.name} ×{cfg.learners}")

    def __call__(self, trainer: Trainer, episode: int) -> None:
        captured, times = _window(trainer, episode, 50)
        self.bar.set_postfix(capture_rate=f"{np.nanmean(captured):.2f}",
                             capture_time=f"{np.nanmean(times):.1f}s" if np.isfinite(times).any() else "-",
                             refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


class _ProgressLog:
    """Stderr not a terminal (nohup, a log file, SLURM, CI): instead of the bar, a log line every ``every``
    episodes with the capture rate and median capture time over those episodes, steps per second of learning and
    the time left."""

    def __init__(self, trainer: Trainer, every: int) -> None:
        self.every = every
        self.first = trainer.completed_episodes()
        self.target = trainer.cfg.train.stop_after or trainer.E
        self.started = time.perf_counter()

    def __call__(self, trainer: Trainer, episode: int) -> None:
        if episode % self.every and episode != self.target:
            return
        captured, times = _window(trainer, episode, self.every)
        times = times[np.isfinite(times)]
        median = f"{np.median(times):.1f} s" if times.size else "-"
        sps = trainer.total_steps() / trainer.learning_time if trainer.learning_time > 0 else 0.0
        elapsed = time.perf_counter() - self.started
        left = elapsed / max(episode - self.first, 1) * max(self.target - episode, 0)
        log.info("episode %d/%d: capture rate %.2f, median capture time %s (last %d episodes, all learners); "
                 "%.0f steps/s; %s left", episode, trainer.E, float(np.nanmean(captured)) if captured.size else 0.0,
                 median, min(self.every, episode), sps, _duration(left))

    def close(self) -> None:
        pass


def _duration(seconds: float) -> str:
    seconds = round(seconds)
    if seconds < 60:
        return f"{seconds} s"
    minutes, seconds = divmod(seconds, 60)
    if minutes < 60:
        return f"{minutes} min {seconds:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


def _progress(cfg: Config, trainer: Trainer) -> _ProgressBar | _ProgressLog | None:
    if not cfg.train.progress or not trainer.learning:
        return None
    if sys.stderr.isatty():
        return _ProgressBar(cfg, trainer)
    target = cfg.train.stop_after or cfg.train.episodes
    return _ProgressLog(trainer, cfg.log.progress_every or max(1, target // 20))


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


def build_results(trainer: Trainer, status: str = "finished") -> dict:
    """The content of ``results.json`` (schema in the README); an ``"interrupted"`` run is not evaluated."""
    if status not in STATUSES:
        raise ValueError(f"status must be one of {list(STATUSES)}, got {status!r}")
    cfg = trainer.cfg
    positions = [list(map(float, p)) for p in cfg.evaluation_positions()]
    rows = []
    frozen = trainer.frozen.cpu().numpy()

    def add(pursuer: str, evader: str, controller: str, policies: dict) -> None:
        times = trainer.evaluate(policies, positions) if policies or pursuer == "learned" else None
        for s, start in enumerate(positions):
            values = [None if frozen[k] else times[k][s] for k in range(trainer.L)]
            rows.append({"evader_start": start, "pursuer": pursuer, "evader": evader, "controller": controller,
                         "capture_time_s": values})

    controllers = ("final", "best") if cfg.eval.every > 0 else ("final",)  # "best": from the periodic evaluation
    for controller in controllers:
        if not trainer.learning or status == "interrupted" or not positions:  # (no starts: not the two-car game)
            break
        policies = {role: (trainer.agents[role].policy() if controller == "final" else
                           trainer.agents[role].policy(trainer.best_actor[role])) for role in trainer.learning}
        if "pursuer" in policies:
            add("learned", "classical", controller, {"pursuer": policies["pursuer"]})
        if "evader" in policies:
            add("classical", "learned", controller, {"evader": policies["evader"]})
        if len(policies) == 2:
            add("learned", "learned", controller, policies)
    classical = trainer.evaluate({}, positions) if status != "interrupted" and positions else []
    for s, start in enumerate(positions if classical else []):
        rows.append({"evader_start": start, "pursuer": "classical", "evader": "classical", "controller": "final",
                     "capture_time_s": [classical[0][s]]})
    returns = gymnasium_scores(trainer, controllers) if status != "interrupted" else {}
    return {
        **returns,
        "game": cfg.game.name,
        "method": cfg.method.name,
        "seed": cfg.seed,
        "learners": cfg.learners,
        "episodes": cfg.train.episodes,
        "completed_episodes": trainer.completed_episodes() if trainer.learning else 0,
        "status": status,
        "learning_time_s": round(trainer.learning_time, 3),
        "compile_time_s": round(trainer.compile_time, 3),
        "steps": trainer.total_steps(),
        "evaluation": rows,
        "diverged": [d.as_dict() for d in trainer.divergences],
    }


def gymnasium_scores(trainer: Trainer, controllers: tuple[str, ...]) -> dict:
    """A game that is a Gymnasium env: ``final_returns`` (and ``best_returns``), per learner the greedy controller's
    mean return over ``eval.final_episodes`` episodes of Gymnasium's own env, ``reset(seed=10_000 + i)`` (None for
    a learner that diverged)."""
    from fuzzytorch.training.scoring import gymnasium_returns

    env_id, episodes = getattr(trainer.game, "gymnasium_id", None), trainer.cfg.eval.final_episodes
    if env_id is None or not trainer.learning or episodes == 0:
        return {}
    role, frozen, out = trainer.learning[0], trainer.frozen.cpu().numpy(), {}
    agent = trainer.agents[role]
    for controller in controllers:
        policy = agent.policy() if controller == "final" else agent.policy(trainer.best_actor[role])
        returns = gymnasium_returns(env_id, policy, trainer.L, episodes, dtype=trainer.dtype,
                                    max_steps=getattr(trainer.cfg.game, "max_steps", None))
        out[f"{controller}_returns"] = [None if frozen[k] else round(float(r), 3) for k, r in
                                        enumerate(returns.mean(1))]
    out["return_episodes"] = episodes
    return out


def _spread(values: list) -> str:
    finite = [v for v in values if v is not None]
    return f"{np.median(finite):.1f} [{min(finite):.1f}–{max(finite):.1f}]" if finite else "— (all diverged)"


def summary_table(results: dict, cfg: Config) -> str:
    """One row per evaluation start: classical, this run (median [min–max] over learners), the paper's value for
    this method where the paper has one; the title says how the run ended when it did not finish."""
    if not hasattr(cfg.game, "case"):  # not the two-car game: Gymnasium's returns, not capture times
        lines = [f"{c} controllers: mean return over {results['return_episodes']} Gymnasium episodes, median "
                 f"{_spread(results[f'{c}_returns'])} over learners"
                 for c in ("final", "best") if f"{c}_returns" in results]
        return "\n".join(["", f"{results['game']} / {results['method']}: learning time "
                           f"{results['learning_time_s']:.1f} s, {results['steps']} steps", *lines, ""])
    rows = results["evaluation"]
    starts = [tuple(r["evader_start"]) for r in rows if r["pursuer"] == r["evader"] == "classical"]
    pairings = sorted({(r["pursuer"], r["evader"]) for r in rows} - {("classical", "classical")})
    controllers = [c for c in ("final", "best")
                   if any(r["controller"] == c and "learned" in (r["pursuer"], r["evader"]) for r in rows)]
    header = ["evader start", "classical"]
    for p, e in pairings:
        header += [f"{p} P vs {e} E ({c})" for c in controllers]
    reference = paper.CAPTURE_TIMES.get(cfg.game.case, {}).get(cfg.method.name)
    if reference and cfg.method.name != "classical":
        header.append(f"paper {cfg.method.name}")
    else:
        reference = None
    lines = [" | ".join(header), " | ".join("---" for _ in header)] if rows else []
    for start in starts:
        def cell(p: str, e: str, c: str, start: tuple = start) -> str:
            match = [r for r in rows if tuple(r["evader_start"]) == start and (r["pursuer"], r["evader"],
                                                                                r["controller"]) == (p, e, c)]
            return format_times(match[0]["capture_time_s"]) if match else "-"

        line = [f"({start[0]:g}, {start[1]:g})", cell("classical", "classical", "final")]
        for p, e in pairings:
            line += [cell(p, e, c) for c in controllers]
        if reference:
            line.append(f"{reference[start]:.1f}" if start in reference else "-")
        lines.append(" | ".join(line))
    ended = "" if results["status"] == "finished" else (
        f" — {results['status'].upper()} after {results['completed_episodes']} of {results['episodes']} episodes")
    title = (f"{results['game']} / {results['method']}{ended}: capture time (s), median [min–max] over "
             f"{results['learners']} learner(s); learning time {results['learning_time_s']:.1f} s, "
             f"{results['steps']} steps")
    return "\n".join(["", title, *lines, ""])
