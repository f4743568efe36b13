"""``results.json`` (:func:`build_results`, schema in the README) and the summary table a run prints."""

from __future__ import annotations

import numpy as np

from fuzzytorch import paper
from fuzzytorch.training.config import Config
from fuzzytorch.training.greedy import GreedyPolicy
from fuzzytorch.training.loop import Trainer
from fuzzytorch.training.stats import format_times

# How a run ended, as results.json's "status" says: every learner played its episodes; stopped at episode ends
# (train.stop_after, Ctrl-C, SIGTERM) and resumable; stopped mid-episode (a second Ctrl-C), resumable exactly but
# not evaluated; every learner diverged.
STATUSES = ("finished", "paused", "interrupted", "diverged")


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
        policies = {role: GreedyPolicy.of(trainer.agents[role], None if controller == "final" else
                                          trainer.best_actor[role]) for role in trainer.learning}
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
    if hasattr(cfg.game, "results") and status != "interrupted":  # a game's own scores (game=multi_pursuer)
        returns.update(cfg.game.results(trainer, controllers))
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
        **({"engine": trainer.engine_name} if trainer.engine_name else {}),  # (not for a method outside the engine)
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
    this method where the paper has one; the title says how the run ended when it did not finish.  On another game:
    Gymnasium's returns of the final and best controllers (or the game's own summary)."""
    if hasattr(cfg.game, "summary") and "capture_rate" in results:
        return cfg.game.summary(results)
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
