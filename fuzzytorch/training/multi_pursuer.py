"""``game=multi_pursuer``: the configuration of :class:`~fuzzytorch.games.multi_pursuer.MultiPursuerGame` for the
trainer: ``n`` pursuer roles that learn, each its own learner (its own actor and critic, the learner dim as every
agent's), against the fleeing evader; scored by capture.

The trainer builds one agent per role, so ``n`` pursuers are ``n`` agents, each its own learner; the game names the
pursuers a role group, so the tick plays them stacked, one ``act`` and one ``learn`` over ``n · L`` lanes
(:class:`~fuzzytorch.training.tick.Tick`, :meth:`~fuzzytorch.agents.base.Agent.stacked`), each lane its pursuer's
own state and random stream.  The periodic evaluation keeps each pursuer's best controller by its greedy return with
the other pursuers classical (:class:`~fuzzytorch.training.scoring.ReturnScoring`); ``results.json`` has the
capture rate and median capture time over ``game.eval_starts`` fixed starts of the classical pursuers and of the
learned ones (all ``n`` learned pursuers of a learner together).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from fuzzytorch import rng
from fuzzytorch._checks import check_input_names, check_mirror, check_range, check_set_counts
from fuzzytorch.agents.inputs import input_names
from fuzzytorch.games.multi_pursuer import MultiPursuerGame, play, plays


@dataclass
class MultiPursuerGameConfig:
    """``game=multi_pursuer game.pursuers=n``: those fields of :class:`MultiPursuerGame` that a run varies (``start``:
    ``ring`` or ``matlab``; ``frame``: ``absolute`` or ``line_of_sight``; the others at the game's defaults), and
    ``eval_starts``, the starts ``results.json``'s capture rates are measured over (the game's own ring starts from the
    keys of :data:`~fuzzytorch.training.scoring.EVALUATION_SEED`; one for ``start=matlab``)."""

    name: str = "multi_pursuer"
    pursuers: int = 3
    evader_speed: float = 1.4  # (the pursuers' is 1 m/s)
    start: str = "ring"
    ring: list[float] = field(default_factory=lambda: [5.0, 10.0])
    jitter: float = 0.0
    frame: str = "absolute"  # or line_of_sight (ours): what the pursuers see and steer by
    eval_starts: int = 200

    def __post_init__(self) -> None:
        self.protocol_game(None, None)  # the game's own checks, at composition
        check_range("game", "eval_starts", self.eval_starts, 1, None)

    def protocol_game(self, cfg: Any, dtype: Any) -> MultiPursuerGame:
        return MultiPursuerGame(self.pursuers, self.start, tuple(self.ring), self.jitter, frame=self.frame,
                                evader_speed=self.evader_speed, dtype=dtype or torch.float64)

    @property
    def learning_roles(self) -> tuple[str, ...]:
        return self.protocol_game(None, None).pursuer_roles

    def strategies(self, game: MultiPursuerGame) -> dict[str, Any]:
        """The classical pursuers and the fleeing evader."""
        return game.strategies()

    def scoring(self, cfg: Any, game: MultiPursuerGame, strategies: dict[str, Any], dtype: Any, device: Any) -> Any:
        """A pursuer's greedy return over ``eval.select_starts`` fixed starts, the others classical."""
        from fuzzytorch.training.scoring import ReturnScoring

        return ReturnScoring(game, cfg.learners, cfg.eval.select_starts, strategies, game.max_steps, device)

    def check_method(self, method: Any) -> None:
        """A fuzzy method that builds its inputs from the observation space, or ``classical``; a mirror-symmetric one
        refused (the game has no mirror), and ``method.n_mfs`` as a list with one count per input."""
        from fuzzytorch.agents import METHODS

        able = sorted(k for k, m in METHODS.items() if m.observation_inputs)
        if method.name != "classical" and not METHODS[method.name].observation_inputs:
            raise ValueError(f"game=multi_pursuer takes method=classical or one of {able}, got {method.name}")
        game = self.protocol_game(None, None)
        check_mirror(method, self.name, hasattr(game, "mirrored"))
        check_input_names(method, self.name, {"pursuer_0": input_names(game.observation_space("pursuer_0"))})
        # one count per input, in the order of the inputs (every pursuer sees the same ones)
        check_set_counts(method, self.name, {"pursuer_0": game.observation_space("pursuer_0").names},
                         f"game.frame={self.frame}")

    def evaluation_keys(self, device: Any = "cpu") -> torch.Tensor:
        """The keys of the evaluation starts (one start for ``start=matlab``)."""
        from fuzzytorch.training.scoring import EVALUATION_SEED

        return rng.learner_keys(EVALUATION_SEED, 1 if self.start == "matlab" else self.eval_starts).to(device)

    def classical_times(self) -> np.ndarray:
        """The classical pursuers' capture times ``(S,)`` over the evaluation starts (NaN: no capture)."""
        game = self.protocol_game(None, None)
        return play(game, game.strategies(), self.evaluation_keys(), 1).capture_time[0].cpu().numpy()

    def results(self, trainer: Any, controllers: tuple[str, ...]) -> dict:
        """``capture_rate`` and ``median_capture_time_s`` over the evaluation starts: ``classical`` (every pursuer
        classical; one number) and ``learned`` (every pursuer its learner's final controller; per learner, None for
        a learner that diverged), and ``learned_best`` with the best controllers where the run kept them."""
        from fuzzytorch.training.greedy import GreedyPolicy

        game, keys = trainer.game, self.evaluation_keys(trainer.device)
        strategies = game.strategies()
        classical = self.classical_times()
        rate, median = {"classical": capture_rate(classical)}, {"classical": median_time(classical)}
        frozen = trainer.frozen.cpu().numpy()
        for controller in controllers if trainer.learning else ():
            key = "learned" if controller == "final" else "learned_best"
            players = dict(strategies)
            for role in trainer.learning:
                snapshot = None if controller == "final" else trainer.best_actor[role]
                players[role] = GreedyPolicy.of(trainer.agents[role], snapshot)
            start = game.reset(keys, torch.zeros_like(keys))
            played = trainer.greedy.play(game, start, players, game.max_steps)  # (compiled with the engine)
            times = plays(game, played, trainer.L, keys.shape[0]).capture_time.cpu().numpy()
            rate[key] = [None if frozen[k] else capture_rate(times[k]) for k in range(trainer.L)]
            median[key] = [None if frozen[k] else median_time(times[k]) for k in range(trainer.L)]
        return {"capture_rate": rate, "median_capture_time_s": median, "evaluation_starts": int(keys.shape[0]),
                "encircles": game.encircles()}

    def summary(self, results: dict) -> str:
        """The lines a run prints: the capture rates and median times, median [min–max] over learners."""
        rate, median = results["capture_rate"], results["median_capture_time_s"]
        lines = ["", f"multi_pursuer ({self.pursuers} pursuers) / {results['method']}: capture rate over "
                 f"{results['evaluation_starts']} starts, median capture time (s); learning time "
                 f"{results['learning_time_s']:.1f} s",
                 f"classical: {rate['classical']:.3f}, {median['classical']}"]
        for key in ("learned", "learned_best"):
            if key in rate:
                lines.append(f"{key}: {_spread(rate[key])}, {_spread(median[key])}")
        return "\n".join([*lines, ""])


def capture_rate(times: np.ndarray) -> float:
    """The share of capture times that are finite (NaN: no capture), rounded to 4 places."""
    return round(float(np.isfinite(times).mean()), 4)


def median_time(times: np.ndarray) -> float | None:
    """The median of the finite capture times (s), None without any."""
    finite = times[np.isfinite(times)]
    return round(float(np.median(finite)), 3) if finite.size else None


def _spread(values: list) -> str:
    finite = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return f"{np.median(finite):.3f} [{min(finite):.3f}–{max(finite):.3f}]" if finite else "—"
