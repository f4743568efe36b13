"""Where the multi-pursuer learners' controllers go over training: the capture rate of every learner's current
controllers along the games, beside the actor's step and the schedules, to see why the final controllers fall
below the best ones at n = 5 and 6.

    python scripts/multi_pursuer_drift.py OUT_DIR [--pursuers 5 6] [--learners 16] [--every 25] [-- OVERRIDE ...]

Trains ``--learners`` learners (seeds 0, 1, …) of ``game=multi_pursuer game.pursuers=n game.frame=line_of_sight
method.n_mfs=[3,7]`` (the README's configuration; its default FACL tuning, 500 games, compiled, no selection games;
the overrides after ``--`` last) and, every ``--every`` games (once every learner has played them), measures:

- the capture rate of the current controllers (all ``n`` pursuers each learner's own, greedy) over the 200
  evaluation starts (:meth:`~fuzzytorch.training.multi_pursuer.MultiPursuerGameConfig.results`);
- the exploration σ and the actor's rate β of that game (the schedules), and the actor's mean ``|Δw|`` per game
  and per consequent since the last measurement (the size of its step);
- the mean ``|TD error|`` a step over those games.

Prints one table per ``n`` and writes ``OUT_DIR/drift_n<n>.json`` (every learner's numbers).  "Best" below is each
learner's highest capture rate among the measurements (an oracle over the checkpoints, not the selection's pick).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from fuzzytorch._io import write_text

ROOT = Path(__file__).resolve().parents[1]


def trace(n: int, learners: int, every: int, overrides: list[str]) -> dict:
    """The measurements of one run of ``n`` pursuers (see the module docstring), as lists per measurement."""
    from hydra import compose, initialize_config_dir

    from fuzzytorch.training import Trainer, register_configs, to_config

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = to_config(compose("config", overrides=[
            "game=multi_pursuer", f"game.pursuers={n}", f"learners={learners}", "game.frame=line_of_sight",
            "method.n_mfs=[3,7]", "train.progress=false", "eval.every=0", *overrides]))
    trainer = Trainer(cfg)
    roles = trainer.learning
    last = {role: trainer.agents[role].controller()["actor.consequents"] for role in roles}
    out: dict = {"game": [], "capture_rate": [], "sigma": [], "beta": [], "actor_step": [], "td": []}

    def measure(t: Trainer, episode: int) -> None:
        if episode % every:
            return
        now = {role: t.agents[role].controller()["actor.consequents"] for role in roles}
        step = torch.stack([(now[r] - last[r]).abs().reshape(t.L, -1).mean(-1) for r in roles]).mean(0) / every
        last.update(now)
        state = t.agents[roles[0]].state()
        out["game"].append(episode)
        out["capture_rate"].append(cfg.game.results(t, ("final",))["capture_rate"]["learned"])
        out["sigma"].append(float(state["noise_std"][0]))
        out["beta"].append(float(state["actor_lr"][0]))
        out["actor_step"].append(step.tolist())
        out["td"].append(np.nanmean(t.td_abs[:, episode - every:episode], axis=1).tolist())

    trainer.callbacks.append(measure)
    trainer.train()
    out["classical"] = cfg.game.results(trainer, ())["capture_rate"]["classical"]
    return out


def table(n: int, run: dict) -> str:
    """The measurements of one run as a markdown table (medians [min–max] over the learners)."""
    rates = np.array([[np.nan if r is None else r for r in row] for row in run["capture_rate"]])  # (checks, L)
    best = np.nanmax(rates, axis=0)
    classical = run["classical"]
    lines = [f"n = {n}: classical {classical:.3f}; each learner's best checkpoint {np.median(best):.3f} "
             f"[{best.min():.3f}–{best.max():.3f}], {int((best >= classical - 0.05).sum())} of {best.size} within "
             f"5 points; at its last {int((rates[-1] >= classical - 0.05).sum())}",
             "", "| game | σ | β | actor's mean abs(Δw) a game | mean abs(TD) a step | capture rate, median [min–max] "
             "| within 5 points of classical |", "|---|---|---|---|---|---|---|"]
    for i, game in enumerate(run["game"]):
        r = rates[i]
        lines.append(f"| {game} | {run['sigma'][i]:.3f} | {run['beta'][i]:.4f} | "
                     f"{np.median(run['actor_step'][i]):.2e} | {np.median(run['td'][i]):.3f} | "
                     f"{np.nanmedian(r):.3f} [{np.nanmin(r):.3f}–{np.nanmax(r):.3f}] | "
                     f"{int((r >= classical - 0.05).sum())} of {r.size} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--pursuers", type=int, nargs="+", default=[5, 6])
    parser.add_argument("--learners", type=int, default=16)
    parser.add_argument("--every", type=int, default=25)
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)
    args = parser.parse_args(argv[:cut])
    if args.every < 1 or args.learners < 1 or any(n < 1 for n in args.pursuers):
        parser.error("--every, --learners and --pursuers must be >= 1")
    overrides = argv[cut + 1:]
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    for n in args.pursuers:
        run = trace(n, args.learners, args.every, overrides)
        write_text(args.out / f"drift_n{n}.json", json.dumps({"overrides": overrides, **run}))
        print(table(n, run), "\n", flush=True)


if __name__ == "__main__":
    main()
