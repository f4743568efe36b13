"""``run(cfg, out_dir)``: train, log to TensorBoard, checkpoint, evaluate and write ``results.json``.

``train.py`` composes the Hydra config and calls :func:`run`; tests call it directly.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch

from fuzzytorch import paper
from fuzzytorch.training.config import Config, config_from_dict, to_config
from fuzzytorch.training.loop import AllLearnersDiverged, Trainer
from fuzzytorch.training.stats import format_times
from fuzzytorch.training.tensorboard import TensorBoardLogger

log = logging.getLogger("fuzzytorch")

def save_checkpoint(path: Path, payload: dict) -> None:
    """Write atomically: an interrupted write never leaves a broken checkpoint behind."""
    tmp = path.with_suffix(".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)


def load_trainer(checkpoint: str | os.PathLike, map_location: str = "cpu") -> Trainer:
    """The trainer of a finished (or paused) run, rebuilt from its ``last.pt`` or ``best.pt``.

    From ``best.pt`` the learned roles' actors are the best controllers seen during training.  Use it to look at a
    run: ``trainer.agents["pursuer"].actor.decision_table()``, ``trainer.evaluate(...)``, paths, figures.
    """
    payload = torch.load(checkpoint, map_location=map_location, weights_only=True)
    cfg = config_from_dict(payload["config"])
    cfg.device = map_location
    trainer = Trainer(cfg)
    trainer.load_state_dict(payload["trainer"])
    for role, controller in payload.get("best_actor", {}).items():
        trainer.agents[role].load_state(controller)
    return trainer


def checkpoint_payload(trainer: Trainer, best: bool = False) -> dict:
    state = trainer.state_dict()
    payload = {"config": _config_dict(trainer.cfg), "trainer": state, "kind": "best" if best else "last"}
    if best:  # the same training state, with each learner's best actor in place of its current one
        payload["best_actor"] = {role: state["best"][role]["actor"] for role in trainer.learning}
    return payload


def _config_dict(cfg: Config) -> dict:
    import dataclasses

    return dataclasses.asdict(cfg)


@contextmanager
def _graceful_interrupt(trainer: Trainer) -> Iterator[None]:
    """Ctrl-C: every learner finishes its current episode, then the run checkpoints and writes its results."""

    def handler(signum: int, frame: Any) -> None:
        if trainer.stop_requested:  # a second Ctrl-C stops at once
            raise KeyboardInterrupt
        log.warning("interrupt: finishing the current episodes, then writing the checkpoint (Ctrl-C again to abort)")
        trainer.stop_requested = True

    previous = signal.getsignal(signal.SIGINT)
    try:
        signal.signal(signal.SIGINT, handler)
    except ValueError:  # not the main thread (e.g. some launchers): no graceful interrupt
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def run(cfg: Any, out_dir: str | os.PathLike) -> dict:
    """Train (unless ``method=classical``), evaluate and write everything into ``out_dir``.

    Returns the content of ``results.json``.
    """
    cfg = to_config(cfg)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1 if cfg.learners < 256 else max(1, torch.get_num_threads()))
    trainer = Trainer(cfg)
    if cfg.resume:
        payload = torch.load(cfg.resume, map_location=cfg.device, weights_only=True)
        _check_resumable(payload["config"], _config_dict(cfg))
        trainer.load_state_dict(payload["trainer"])
        log.info("resumed from %s at episode %d", cfg.resume, trainer.completed_episodes())

    logger = TensorBoardLogger(out / "tensorboard", trainer)
    trainer.callbacks.append(logger)
    trainer.callbacks.append(_Checkpointer(out, cfg.train.checkpoint_every))
    progress = _progress_bar(cfg, trainer)
    if progress is not None:
        trainer.callbacks.append(progress)
    error: BaseException | None = None
    try:
        if trainer.learning:
            with _graceful_interrupt(trainer):
                trainer.train()
    except AllLearnersDiverged as exc:
        error = exc
    finally:
        if progress is not None:
            progress.close()
        save_checkpoint(out / "last.pt", checkpoint_payload(trainer))
        if trainer.learning:
            save_checkpoint(out / "best.pt", checkpoint_payload(trainer, best=True))
    if error is not None:
        logger.close()
        raise error

    results = build_results(trainer)
    (out / "results.json").write_text(json.dumps(results, indent=1))
    logger.finish(trainer, results)
    logger.close()
    print(summary_table(results, cfg))
    return results


class _Checkpointer:
    def __init__(self, out: Path, every: int) -> None:
        self.out, self.every = out, every

    def __call__(self, trainer: Trainer, episode: int) -> None:
        if episode % self.every == 0:
            save_checkpoint(self.out / "last.pt", checkpoint_payload(trainer))


class _Progress:
    def __init__(self, bar: Any) -> None:
        self.bar = bar

    def __call__(self, trainer: Trainer, episode: int) -> None:
        stats = trainer.episode_stats(episode)
        window = range(max(1, episode - 49), episode + 1)
        captured = np.concatenate([trainer.episode_stats(i)["captured"] for i in window])
        times = np.concatenate([trainer.episode_stats(i)["capture_time"] for i in window])
        self.bar.set_postfix(capture_rate=f"{np.nanmean(captured):.2f}",
                             capture_time=f"{np.nanmean(times):.1f}s" if np.isfinite(times).any() else "-",
                             refresh=False)
        del stats
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def _progress_bar(cfg: Config, trainer: Trainer) -> _Progress | None:
    if not cfg.train.progress or not sys.stderr.isatty() or not trainer.learning:
        return None
    from tqdm import tqdm

    return _Progress(tqdm(total=cfg.train.episodes, initial=trainer.completed_episodes(), unit="episode",
                          desc=f"{cfg.game.name} {cfg.method.name} ×{cfg.learners}"))


def _check_resumable(saved: dict, current: dict) -> None:
    """A checkpoint resumes only the run that wrote it (the budget may grow; nothing else may change)."""
    for key in ("game", "method", "learners", "seed", "dtype"):
        if saved[key] != current[key]:
            raise ValueError(f"resume: the checkpoint's {key} ({saved[key]!r}) differs from this run's "
                             f"({current[key]!r})")


def build_results(trainer: Trainer) -> dict:
    """The content of ``results.json`` (schema in the README)."""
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

    for controller in ("final", "best"):
        if not trainer.learning:
            break
        policies = {role: (trainer.agents[role].policy() if controller == "final" else
                           trainer.agents[role].policy(trainer.best_actor[role])) for role in trainer.learning}
        if "pursuer" in policies:
            add("learned", "classical", controller, {"pursuer": policies["pursuer"]})
        if "evader" in policies:
            add("classical", "learned", controller, {"evader": policies["evader"]})
        if len(policies) == 2:
            add("learned", "learned", controller, policies)
    classical = trainer.evaluate({}, positions)
    for s, start in enumerate(positions):
        rows.append({"evader_start": start, "pursuer": "classical", "evader": "classical", "controller": "final",
                     "capture_time_s": [classical[0][s]]})
    return {
        "game": cfg.game.name,
        "method": cfg.method.name,
        "seed": cfg.seed,
        "learners": cfg.learners,
        "episodes": cfg.train.episodes,
        "learning_time_s": round(trainer.learning_time, 3),
        "compile_time_s": round(trainer.compile_time, 3),
        "steps": trainer.total_steps(),
        "evaluation": rows,
        "diverged": [d.as_dict() for d in trainer.divergences],
    }


def summary_table(results: dict, cfg: Config) -> str:
    """One row per evaluation start: classical, this run (median [min–max] over learners), the paper's value for
    this method where the paper has one."""
    rows = results["evaluation"]
    starts = [tuple(r["evader_start"]) for r in rows if r["pursuer"] == r["evader"] == "classical"]
    pairings = sorted({(r["pursuer"], r["evader"]) for r in rows} - {("classical", "classical")})
    header = ["evader start", "classical"]
    for p, e in pairings:
        header += [f"{p} P vs {e} E ({c})" for c in ("final", "best")]
    reference = paper.CAPTURE_TIMES.get(cfg.game.case, {}).get(cfg.method.name)
    if reference and cfg.method.name != "classical":
        header.append(f"paper {cfg.method.name}")
    else:
        reference = None
    lines = [" | ".join(header), " | ".join("---" for _ in header)]
    for start in starts:
        def cell(p: str, e: str, c: str, start: tuple = start) -> str:
            match = [r for r in rows if tuple(r["evader_start"]) == start and (r["pursuer"], r["evader"],
                                                                                r["controller"]) == (p, e, c)]
            return format_times(match[0]["capture_time_s"]) if match else "-"

        line = [f"({start[0]:g}, {start[1]:g})", cell("classical", "classical", "final")]
        for p, e in pairings:
            line += [cell(p, e, "final"), cell(p, e, "best")]
        if reference:
            line.append(f"{reference[start]:.1f}" if start in reference else "-")
        lines.append(" | ".join(line))
    title = (f"{results['game']} / {results['method']}: capture time (s), median [min–max] over "
             f"{results['learners']} learner(s); learning time {results['learning_time_s']:.1f} s, "
             f"{results['steps']} steps")
    return "\n".join(["", title, *lines, ""])
