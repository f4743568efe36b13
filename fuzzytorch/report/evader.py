"""The evader that learns when to turn: the report's section on §8's hypothesis (``game=case3_distance``).

"We will include position as an input to the FLC and then we hypothesize that the evader will then learn how and
when to turn."  The runs of this section are case-3 runs in which the evader learns, with or without the distance
``D`` as an input (``game.distance_input``), against a learning pursuer (``game.learners=both``) or against the
classical pursuer (``game.learners=evader``).  Every learned evader is played against the **classical pursuer**
from the evaluation starts and compared with two classical evaders in the same game:

- the **LOS run-away** evader of cases 1 and 3 (steer along the line of sight, away from the pursuer);
- the **turning** evader of eqs. (44)–(46): the same until the pursuer is within ``d = L_p / tan(u_p,max)``
  (0.55 m), then turn to the pursuer's opposite heading.  The paper uses it in case 2; here it plays case 3's
  game (case 1's cars), so that a learned evader that turns has a hand-written counterpart.

A learned evader **turns** in a game when its heading changes by more than :data:`TURN_ANGLE` while the pursuer
is within ``game.distance_range`` (2 d by default, the span of the distance's sets): the LOS evader, chased from
behind, keeps its heading there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fuzzytorch.games import ClassicalEvader, capture_times, classical_policies
from fuzzytorch.report.figures import save_figure
from fuzzytorch.report.runs import Checkpoints, RunSummary, Start, load_payload, start_label
from fuzzytorch.report.statistics import play
from fuzzytorch.report.tables import markdown_table

TURN_ANGLE = math.pi / 4  # heading change (rad) near the pursuer that counts as a turn


def is_evader_experiment(run: RunSummary) -> bool:
    """Whether ``run`` belongs to this section rather than to the case tables: a game other than ``case<n>``
    (``case3_distance``), or case 3 with the evader learning alone."""
    return run.game != f"case{run.case}" or (run.case == 3 and run.learned_roles == ["evader"])


@dataclass
class EvaderGames:
    """A run's learned evaders against the classical pursuer, with the classical evaders beside them."""

    run: RunSummary
    sees_distance: bool
    pursuer_learned: bool  # whether the evader trained against a learning pursuer
    starts: list[Start]
    learned: np.ndarray  # (L, S) capture times (s), inf: no capture within the time limit
    turned: np.ndarray  # (L, S) bool
    los: np.ndarray  # (S,) the LOS run-away evader
    turning: np.ndarray  # (S,) the turning evader of eqs. (44)-(46)
    turning_turned: np.ndarray  # (S,) bool: the same turn test on the turning evader (a check of the test)
    paths: tuple[np.ndarray, np.ndarray]  # learned games: pursuer, evader (L, S, n + 1, 2)
    classical_paths: dict[str, tuple[np.ndarray, np.ndarray]]  # "los", "turning": (S, n + 1, 2) each


def _times(values: Sequence) -> np.ndarray:
    return np.array([[math.inf if t is None else t for t in row] for row in values], dtype=float) \
        if values and isinstance(values[0], list) else np.array([math.inf if t is None else t for t in values])


def turned(pursuer: np.ndarray, evader: np.ndarray, radius: float, angle: float = TURN_ANGLE) -> np.ndarray:
    """Bool ``(*B)``: the evader's heading (from its path, ``(*B, n + 1, 2)``) changes by more than ``angle``
    between the first step with the pursuer within ``radius`` and any later step of the game."""
    step = np.diff(evader, axis=-2)  # (*B, n, 2)
    moving = np.linalg.norm(step, axis=-1) > 1e-9  # a finished game holds its positions
    heading = np.arctan2(step[..., 1], step[..., 0])
    near = (np.linalg.norm(pursuer[..., 1:, :] - evader[..., 1:, :], axis=-1) <= radius) & moving
    out = np.zeros(near.shape[:-1], dtype=bool)
    for index in np.ndindex(*near.shape[:-1]):
        where = np.flatnonzero(near[index])
        if where.size:
            h = heading[index][where[0]:][moving[index][where[0]:]]
            change = np.abs(np.angle(np.exp(1j * (h - h[0]))))
            out[index] = bool(change.max() > angle)
    return out


def evader_games(run: RunSummary, checkpoints: Checkpoints) -> EvaderGames | None:
    """Play ``run``'s final evaders (its ``last.pt``) against the classical pursuer; None without a checkpoint."""
    trainer = checkpoints.trainer(run, "last")
    if trainer is None or "evader" not in run.learned_roles:
        return None
    payload = load_payload(run.path / "last.pt") or {}
    game_cfg = payload.get("config", {}).get("game", {})
    radius = float(game_cfg.get("distance_range") or 2 * trainer.game.turn_distance)
    starts = run.starts
    times, paths = play(trainer, ("classical", "learned"), starts)
    game = trainer.game.rules
    pursuer, los_evader = classical_policies(game)
    turning_evader = ClassicalEvader(case=2, max_steer=game.evader_max_steer, turn_distance=game.turn_distance)
    classical_paths, classical_times = {}, {}
    for name, evader in (("los", los_evader), ("turning", turning_evader)):
        t, p = capture_times(game, pursuer, evader, starts, return_paths=True)
        classical_times[name] = _times(t)
        classical_paths[name] = (p.pursuer.numpy(), p.evader.numpy())
    pursuer_path, evader_path = paths.pursuer.numpy(), paths.evader.numpy()
    return EvaderGames(
        run=run, sees_distance="evader" in (game_cfg.get("distance_input") or []),
        pursuer_learned="pursuer" in run.learned_roles, starts=list(starts), learned=_times(times),
        turned=turned(pursuer_path, evader_path, radius), los=classical_times["los"],
        turning=classical_times["turning"], turning_turned=turned(*classical_paths["turning"], radius),
        paths=(pursuer_path, evader_path), classical_paths=classical_paths)


def _fmt(values: np.ndarray) -> str:
    finite = values[np.isfinite(values)]
    escaped = int((~np.isfinite(values)).sum())
    if values.size == 1:
        return f"{values[0]:.1f}" if finite.size else "no capture"
    if finite.size == 0:
        return f"no capture ({escaped}/{values.size})"
    text = f"{np.median(values):.1f} [{finite.min():.1f}–{finite.max():.1f}]" if escaped * 2 < values.size else \
        f"no capture (median; captures {finite.min():.1f}–{finite.max():.1f})"
    return text + (f", {escaped} escape" if escaped else "")


def _setting(g: EvaderGames) -> str:
    return (f"evader {'with' if g.sees_distance else 'without'} D, trained against the "
            f"{'learning' if g.pursuer_learned else 'classical'} pursuer")


def table_evader_games(games: Sequence[EvaderGames]) -> str:
    """Per run and start: the classical evaders' capture times, the learned evaders' median [min–max] and the
    share of learned evaders that turn, all against the classical pursuer."""
    rows = []
    for g in games:
        for j, s in enumerate(g.starts):
            rows.append([f"{g.run.method}, {_setting(g)}", start_label(s), _fmt(g.los[j:j + 1]),
                         _fmt(g.turning[j:j + 1]), _fmt(g.learned[:, j]),
                         f"{int(g.turned[:, j].sum())}/{g.learned.shape[0]}"])
    return markdown_table(["run", "evader start", "LOS run-away evader", "turning evader, eqs. (44)–(46)",
                           "learned evader (final), capture time (s)", "learned evaders that turn"], rows)


def summary(g: EvaderGames) -> dict[str, float | None]:
    """Per learner, the mean over starts of its capture time ÷ the LOS evader's (a game without capture counting
    as infinitely long), its median over learners; the shares of learners that outlast the LOS evader, that
    escape (no capture within the time limit) from some start, and that turn from some start.  ``vs_turning``
    likewise against the turning evader, None where that evader is never caught (its ratio means nothing)."""
    vs_los = np.mean(g.learned / g.los, axis=1)
    caught = np.isfinite(g.turning)
    vs_turning = np.mean(g.learned[:, caught] / g.turning[caught], axis=1) if caught.any() else None
    return {"learners": float(g.learned.shape[0]), "median_vs_los": float(np.median(vs_los)),
            "median_vs_turning": None if vs_turning is None else float(np.median(vs_turning)),
            "share_turn_somewhere": float(g.turned.any(axis=1).mean()),
            "share_longer_than_los": float((vs_los > 1.0 + 1e-9).mean()),
            "share_escape_somewhere": float((~np.isfinite(g.learned)).any(axis=1).mean()),
            "turning_escapes": int((~caught).sum())}


def figure_turns(g: EvaderGames, start: int, path: Path) -> Path:
    """The median learner's game (by its capture time from ``start``) beside the two classical evaders' games."""
    from fuzzytorch.report.figures import _figure

    order = np.argsort(g.learned[:, start], kind="stable")
    k = int(order[(len(order) - 1) // 2])
    fig, axes = _figure(1, 3, 4.6, 4.4)
    games = [(f"learned evader (learner {k}, median)", g.paths[0][k, start], g.paths[1][k, start],
              g.learned[k, start], bool(g.turned[k, start])),
             ("LOS run-away evader", *(p[start] for p in g.classical_paths["los"]), g.los[start], False),
             ("turning evader, eqs. (44)-(46)", *(p[start] for p in g.classical_paths["turning"]), g.turning[start],
              bool(g.turning_turned[start]))]
    for ax, (title, pursuer, evader, time, turn) in zip(axes[0], games, strict=True):
        ax.plot(pursuer[:, 0], pursuer[:, 1], color="tab:blue", label="pursuer (classical)")
        ax.plot(evader[:, 0], evader[:, 1], color="tab:red", label="evader")
        ax.plot(*pursuer[0], "o", color="tab:blue")
        ax.plot(*evader[0], "o", color="tab:red")
        ax.plot(*evader[-1], "x", color="black")
        ax.set_title(f"{title}\n{'no capture' if not math.isfinite(time) else f'captured at {time:.1f} s'}"
                     f"{', turns' if turn else ''}", fontsize="small")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize="x-small")
    fig.suptitle(f"{g.run.method}, {_setting(g)}: from {start_label(g.starts[start])}", fontsize="medium")
    fig.tight_layout()
    save_figure(fig, path)
    return path


def section_evader(runs: Sequence[RunSummary], out: Path, checkpoints: Checkpoints | None = None) -> str:
    """The report's section on the evader that learns when to turn ("" when the sweep has none of its runs)."""
    runs = [r for r in runs if is_evader_experiment(r)]
    if not runs:
        return ""
    checkpoints = checkpoints or Checkpoints()
    games = [g for g in (evader_games(r, checkpoints) for r in sorted(runs, key=lambda r: r.path)) if g]
    if not games:
        return "## The evader that learns when to turn (§8)\n\n_No checkpoints of its runs in this sweep._"
    parts = ["## The evader that learns when to turn (§8)",
             "Final learned evaders against the **classical pursuer**, from the evaluation starts; beside them the "
             "LOS run-away evader and the turning evader of eqs. (44)–(46) in the same game (case 3's cars). "
             f"A learned evader *turns* when its heading changes by more than {math.degrees(TURN_ANGLE):.0f}° "
             "while the pursuer is within the distance sets' span (2 d = 1.1 m). Longer is better for the evader.",
             table_evader_games(games)]
    rows = []
    for g in games:
        s = summary(g)
        rows.append([f"{g.run.method}, {_setting(g)}", str(int(s["learners"])), f"{s['median_vs_los']:.3f}",
                     f"{s['share_longer_than_los']:.0%}", f"{s['share_escape_somewhere']:.0%}",
                     f"{s['share_turn_somewhere']:.0%}",
                     "— (never caught)" if s["median_vs_turning"] is None else f"{s['median_vs_turning']:.3f}"])
    escapes = summary(games[0])["turning_escapes"]
    parts.append("Per learner, the mean over the starts of its capture time ÷ the LOS run-away evader's (a game "
                 "without capture counts as infinitely long), median over learners; the shares of learners that "
                 "outlast the LOS evader, that escape from some start, and that turn from some start"
                 + (f". The turning evader is never caught from {escapes} of the {len(games[0].starts)} starts "
                    "in this game (60 s limit)" if escapes else "") + ":")
    parts.append(markdown_table(["run", "learners", "÷ LOS run-away", "outlast LOS", "escape from some start",
                                 "turn from some start", "÷ turning evader"], rows))
    for i, g in enumerate(games):
        start = int(np.argmax(g.turned.mean(axis=0)))  # the start where most learned evaders turn
        figure = figure_turns(g, start, out / f"evader_turns_{i}.png")
        parts.append(f"![paths]({figure.name})\n\n*{g.run.method}, {_setting(g)}: the median learner's game from "
                     f"{start_label(g.starts[start])} (the start where most of its evaders turn), beside the "
                     "classical evaders' games.*")
    return "\n\n".join(parts)
