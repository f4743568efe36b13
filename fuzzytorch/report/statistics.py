"""Statistics over learners: within 5 % of classical, the median learner, replayed games and path distances,
learning curves (definitions in :mod:`fuzzytorch.report`)."""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from fuzzytorch.games import capture_times, classical_policies
from fuzzytorch.report.runs import CLASSICAL, Pairing, RunSummary, Start, load_payload


def share_within_classical(runs: Sequence[RunSummary], role: str, controller: str,
                           tolerance: float = 0.05) -> tuple[int, int]:
    """``(k, n)``: of ``n`` learners (diverged ones included, as failures), ``k`` are within ``tolerance`` of the
    classical strategy at every evaluation start (definition in the module docstring)."""
    pairing = ("learned", "classical") if role == "pursuer" else ("classical", "learned")
    good = total = 0
    for run in runs:
        times, classical = run.times(pairing, controller), run.classical
        if not times:
            continue
        for k in range(run.learners):
            ok = True
            for start, values in times.items():
                reference, value = classical.get(start), values[k]
                if reference is None:
                    continue
                if role == "pursuer":
                    ok &= value is not None and value <= (1 + tolerance) * reference
                else:
                    ok &= value is None or value >= (1 - tolerance) * reference
            good += bool(ok)
            total += 1
    return good, total


def evaluation_seconds(run: RunSummary) -> float | None:
    """Time the run spent in the periodic greedy evaluations that keep the best controller (from ``last.pt``)."""
    path = run.checkpoint("last")
    payload = load_payload(path) if path is not None else None
    try:
        return float(payload["trainer"]["time"]["eval"])
    except (KeyError, TypeError):
        return None


@dataclass(frozen=True)
class LearnerRef:
    """Learner ``index`` of ``run``."""

    run: RunSummary
    index: int


def learner_ranking(runs: Sequence[RunSummary], role: str, controller: str = "best") -> list[LearnerRef]:
    """The learners of ``role``, best first (the ranking of the module docstring; diverged learners left out)."""
    pairing = ("learned", "classical") if role == "pursuer" else ("classical", "learned")
    keyed = []
    for run in runs:
        times = run.times(pairing, controller) or run.times(pairing, "final")
        if not times:
            continue
        for k in range(run.learners):
            if k in run.diverged_learners:
                continue
            values = [v[k] for v in times.values()]
            captured = [v for v in values if v is not None]
            misses = len(values) - len(captured)
            mean = float(np.mean(captured)) if captured else math.inf
            key = (misses, mean) if role == "pursuer" else (-misses, -mean)
            keyed.append((key, len(keyed), LearnerRef(run, k)))
    return [ref for _, _, ref in sorted(keyed, key=lambda item: item[:2])]


def median_learner(runs: Sequence[RunSummary], role: str, controller: str = "best") -> LearnerRef | None:
    """The learner at position ⌊(n − 1) / 2⌋ of :func:`learner_ranking` (None if there is none)."""
    ranking = learner_ranking(runs, role, controller)
    return ranking[(len(ranking) - 1) // 2] if ranking else None


def play(trainer: Any, pairing: Pairing, starts: Sequence[Start]) -> tuple[list, Any]:
    """Play every learner's greedy controllers (its current actors) from ``starts``: ``(times [L][S], Paths)``.

    For the classical pair the batch has no learner dimension (``[S]`` and paths ``(S, n + 1, 2)``).
    """
    game = trainer.game.rules
    pursuer, evader = classical_policies(game)
    if pairing[0] == "learned":
        pursuer = trainer.agents["pursuer"].policy()
    if pairing[1] == "learned":
        evader = trainer.agents["evader"].policy()
    positions = torch.tensor(starts, dtype=trainer.dtype, device=trainer.device)
    learners = None if pairing == CLASSICAL else trainer.L
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny tensors: threads cost more than they give (3-4x here)
    try:
        return capture_times(game, pursuer, evader, positions, return_paths=True, learners=learners)
    finally:
        torch.set_num_threads(threads)


def game_steps(times: Any, max_steps: int, time_step: float) -> np.ndarray:
    """Steps each game lasted: its capture time / T, or ``max_steps`` without capture (same nesting as ``times``)."""
    return np.vectorize(lambda t: max_steps if t is None or np.isnan(t) else round(t / time_step), otypes=[int])(
        np.array(times, dtype=float))


def mean_path_distance(learned: torch.Tensor | np.ndarray, classical: torch.Tensor | np.ndarray, learned_steps: int,
                       classical_steps: int) -> float:
    """Mean over t = 0 … N of ‖learned[t] − classical[t]‖, N the longer game, each ``(≥ steps + 1, 2)`` path held at
    its final position after its game ended."""
    a = np.asarray(learned, dtype=float)[: learned_steps + 1]
    b = np.asarray(classical, dtype=float)[: classical_steps + 1]
    n = max(len(a), len(b))
    a = np.concatenate([a, np.repeat(a[-1:], n - len(a), axis=0)])
    b = np.concatenate([b, np.repeat(b[-1:], n - len(b), axis=0)])
    return float(np.linalg.norm(a - b, axis=-1).mean())


def path_distances(trainer: Any, pairing: Pairing, starts: Sequence[Start]) -> dict[str, np.ndarray]:
    """For each learned car of ``pairing``, the distance ``(L, S)`` between its path and the classical path."""
    game = trainer.game.rules
    times, paths = play(trainer, pairing, starts)
    classical_times_, classical_paths = play(trainer, CLASSICAL, starts)
    steps = game_steps(times, game.max_steps, game.time_step)
    classical_steps = game_steps(classical_times_, game.max_steps, game.time_step)
    out = {}
    for i, car in enumerate(("pursuer", "evader")):
        if pairing[i] != "learned":
            continue
        learned, reference = getattr(paths, car).cpu(), getattr(classical_paths, car).cpu()
        out[car] = np.array([[mean_path_distance(learned[k, s], reference[s], steps[k, s], classical_steps[s])
                              for s in range(len(starts))] for k in range(trainer.L)])
    return out


@dataclass
class Curves:
    """Per-learner learning curves ``(L, E)``, smoothed over ``window`` episodes (NaN where not played)."""

    capture_time: np.ndarray
    capture_rate: np.ndarray
    window: int
    source: str  # "checkpoint" (per learner) or "tensorboard" (the logged medians only)


def smooth_records(capture_step: np.ndarray, lengths: np.ndarray, time_step: float, window: int) -> Curves:
    """Trailing means over ``window`` episodes of each learner's capture time (captured episodes only) and capture
    rate (episodes played), from the trainer's records (``capture_step``: −1 without capture; ``lengths``: 0 for
    an episode not played)."""
    played = lengths > 0
    captured = (capture_step >= 0) & played
    time = np.where(captured, capture_step * time_step, 0.0)

    def trailing(x: np.ndarray) -> np.ndarray:
        c = np.cumsum(x, axis=1, dtype=float)
        c[:, window:] = c[:, window:] - c[:, :-window]
        return c

    n_played, n_captured = trailing(played), trailing(captured)
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(n_played > 0, n_captured / n_played, np.nan)
        mean_time = np.where(n_captured > 0, trailing(time) / n_captured, np.nan)
    rate[~played] = np.nan
    mean_time[~played] = np.nan
    return Curves(mean_time, rate, window, "checkpoint")


def learning_curves(run: RunSummary, window: int | None = None) -> Curves | None:
    """The run's curves from ``last.pt`` (every learner), else from TensorBoard (medians), else None."""
    window = window or max(1, run.episodes // 50)
    path = run.checkpoint("last")
    payload = load_payload(path) if path is not None else None
    try:
        records = payload["trainer"]["records"]
        return smooth_records(records["capture_step"].numpy(), records["lengths"].numpy(),
                              float(payload["config"]["game"]["time_step"]), window)
    except (KeyError, TypeError):  # no checkpoint, or one without records: fall back on TensorBoard
        return _tensorboard_curves(run, window)


def _tensorboard_curves(run: RunSummary, window: int) -> Curves | None:
    log_dir = run.path / "tensorboard"
    if not log_dir.exists():
        return None
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(log_dir))
    events.Reload()
    tags = set(events.Tags().get("scalars", []))
    series = {}
    for tag in ("charts/capture_time", "charts/capture_rate"):
        values = np.full(run.episodes, np.nan)
        for event in events.Scalars(tag) if tag in tags else []:
            if 1 <= event.step <= run.episodes:
                values[event.step - 1] = event.value
        series[tag] = values[None]
    if not np.isfinite(series["charts/capture_rate"]).any():
        return None
    return Curves(series["charts/capture_time"], series["charts/capture_rate"], 1, "tensorboard")


def pool_curves(curves: Sequence[Curves]) -> Curves:
    """The learners of several runs' curves together (padded with NaN to the longest run)."""
    episodes = max(c.capture_rate.shape[1] for c in curves)

    def pad(x: np.ndarray) -> np.ndarray:
        return np.pad(x, ((0, 0), (0, episodes - x.shape[1])), constant_values=np.nan)

    return Curves(np.concatenate([pad(c.capture_time) for c in curves]),
                  np.concatenate([pad(c.capture_rate) for c in curves]), max(c.window for c in curves),
                  "checkpoint" if all(c.source == "checkpoint" for c in curves) else "tensorboard")


def curve_bands(values: np.ndarray) -> dict[str, np.ndarray]:
    """Per episode over learners: min, 25 %, median, 75 %, max (NaN where no learner has a value)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN episodes
        q = np.nanpercentile(values, [0, 25, 50, 75, 100], axis=0)
    return dict(zip(("min", "q25", "median", "q75", "max"), q, strict=True))


# ---------------------------------------------------------------------------------------------- learning speed
@dataclass
class LearningSpeed:
    """How fast a group of runs' learners reached the classical strategy, from their periodic greedy evaluations
    (the rounds that keep the best controller, on the selection starts).

    ``share[r]``: of the learners evaluated in round ``r`` (episode ``episodes[r]``), the share within the tolerance
    of classical at every selection start.  Per learner (``first_*``, NaN for a learner that never got there): the
    first round's episode, its own environment steps then, and the training wall time then (a batch's learners
    share one clock; a method that trains its learners one at a time has one clock each).
    """

    episodes: np.ndarray
    share: np.ndarray
    learners: int
    first_episode: np.ndarray
    first_steps: np.ndarray
    first_seconds: np.ndarray
    seconds: np.ndarray  # (R,) median over the group's learners of the training wall time at each round


def within_classical(times: np.ndarray, classical: Sequence[float | None], role: str,
                     tolerance: float = 0.05) -> np.ndarray:
    """Bool ``(L,)``: capture times ``(L, S)`` (NaN: no capture) within ``tolerance`` of the classical ones at
    every start (the definition of the module docstring; a start where the classical pair does not capture
    imposes no condition)."""
    ok = np.ones(times.shape[0], dtype=bool)
    for s, reference in enumerate(classical):
        if reference is None:
            continue
        column = times[:, s]
        if role == "pursuer":
            ok &= np.isfinite(column) & (column <= (1 + tolerance) * reference)
        else:
            ok &= ~np.isfinite(column) | (column >= (1 - tolerance) * reference)
    return ok


def _selection_classical(payload: dict) -> list[float | None]:
    """The classical pair's capture times from the run's selection starts (replayed: they are deterministic)."""
    from fuzzytorch.training.config import config_from_dict
    from fuzzytorch.training.loop import default_select_positions

    cfg = config_from_dict(payload["config"])
    game = cfg.game.build()
    positions = cfg.eval.select_positions or default_select_positions(cfg.train.start_grid, cfg.train.start_extent)
    return capture_times(game, *classical_policies(game), positions)


def learning_speed(runs: Sequence[RunSummary], role: str, tolerance: float = 0.05) -> LearningSpeed | None:
    """:class:`LearningSpeed` of ``role`` pooled over ``runs`` (None if none recorded per-start evaluations)."""
    rounds: dict[int, list[np.ndarray]] = {}
    clocks: dict[int, list[np.ndarray]] = {}
    firsts: list[tuple[float, float, float]] = []
    for run in runs:
        path = run.checkpoint("last")
        payload = load_payload(path) if path is not None else None
        history = payload["trainer"].get("eval_history", []) if payload else []
        if not history or f"{role}_times" not in history[0]:
            continue
        classical = _selection_classical(payload)
        first = np.full((run.learners, 3), np.nan)
        for record in history:
            evaluated = np.asarray(record["steps"], dtype=float) >= 0
            within = within_classical(np.asarray(record[f"{role}_times"], dtype=float), classical, role, tolerance)
            seconds = np.broadcast_to(np.asarray(record["learning_time_s"], dtype=float), evaluated.shape)
            rounds.setdefault(int(record["episode"]), []).append(within[evaluated])
            clocks.setdefault(int(record["episode"]), []).append(seconds[evaluated])
            new = evaluated & within & np.isnan(first[:, 0])
            first[new] = np.stack([np.full(new.sum(), float(record["episode"])),
                                   np.asarray(record["steps"], dtype=float)[new], seconds[new]], axis=1)
        firsts.extend(map(tuple, first))
    if not rounds:
        return None
    episodes = np.array(sorted(rounds), dtype=float)
    share = np.array([np.concatenate(rounds[int(e)]).mean() for e in episodes])
    seconds = np.array([np.median(np.concatenate(clocks[int(e)])) for e in episodes])
    first = np.array(firsts).reshape(-1, 3)
    return LearningSpeed(episodes, share, len(first), first[:, 0], first[:, 1], first[:, 2], seconds)
