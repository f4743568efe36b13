"""``results.json`` (:func:`build_results`, schema in the README) and the summary table a run prints."""

from __future__ import annotations

from fuzzytorch import paper
from fuzzytorch.training.config import Config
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
        if not trainer.learning or status == "interrupted":
            break
        policies = {role: (trainer.agents[role].policy() if controller == "final" else
                           trainer.agents[role].policy(trainer.best_actor[role])) for role in trainer.learning}
        if "pursuer" in policies:
            add("learned", "classical", controller, {"pursuer": policies["pursuer"]})
        if "evader" in policies:
            add("classical", "learned", controller, {"evader": policies["evader"]})
        if len(policies) == 2:
            add("learned", "learned", controller, policies)
    classical = trainer.evaluate({}, positions) if status != "interrupted" else []
    for s, start in enumerate(positions if classical else []):
        rows.append({"evader_start": start, "pursuer": "classical", "evader": "classical", "controller": "final",
                     "capture_time_s": [classical[0][s]]})
    return {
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


def summary_table(results: dict, cfg: Config) -> str:
    """One row per evaluation start: classical, this run (median [min–max] over learners), the paper's value for
    this method where the paper has one; the title says how the run ended when it did not finish."""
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
