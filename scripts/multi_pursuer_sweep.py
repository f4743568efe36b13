"""The multi-pursuer report: capture rate and time against the number of pursuers, classical and learned, beside the
encirclement condition n · asin(v_p/v_e) ≥ π; and the paths of a capture and of an escape.

    python scripts/multi_pursuer_sweep.py OUT_DIR [--pursuers 2 3 4 5 6] [--learners 16] [--episodes 500]
        [--eager] [--no-train] [-- OVERRIDE ...]
    python scripts/multi_pursuer_sweep.py OUT_DIR --fit [--pursuers 4]      # what the fuzzy actor can express

Trains ``--learners`` learners (seeds 0, 1, …) of ``game=multi_pursuer game.pursuers=n`` (its default FACL, with the
overrides after ``--``; compiled, or eagerly with ``--eager``) for each ``n`` into ``OUT_DIR/n<n>/`` (a run whose
``results.json`` is there already is read, not trained again; with ``--no-train`` a missing one is left out), then
writes ``OUT_DIR/multi_pursuer.md`` (the table), ``OUT_DIR/multi_pursuer_sweep.png`` and
``OUT_DIR/multi_pursuer_paths.png`` (the README's figures are these, copied into ``docs/``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
import torch

from fuzzytorch._io import write_text, write_with
from fuzzytorch.training.multi_pursuer import capture_rate, median_time

ROOT = Path(__file__).resolve().parents[1]


def train(n: int, learners: int, episodes: int, out: Path, overrides: list[str], allowed: bool, compiled: bool = True
          ) -> dict | None:
    """The results of ``n`` pursuers' run (trained now unless ``out/results.json`` exists, or not ``allowed``)."""
    if (out / "results.json").exists():
        return json.loads((out / "results.json").read_text())
    if not allowed:
        return None
    from hydra import compose, initialize_config_dir

    from fuzzytorch.training import register_configs, run, to_config

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=["game=multi_pursuer", f"game.pursuers={n}", f"learners={learners}",
                                           f"train.episodes={episodes}", f"train.compile={str(compiled).lower()}",
                                           "train.progress=false",
                                           *overrides])
    return run(to_config(cfg), out)


def classical(n: int, starts: int = 200) -> tuple[dict, dict]:
    """The classical pursuers' capture rate and median capture time over the evaluation starts (as results.json)."""
    from fuzzytorch.training.multi_pursuer import MultiPursuerGameConfig

    cfg = MultiPursuerGameConfig(pursuers=n, eval_starts=starts)
    times = cfg.classical_times()
    return {"classical": capture_rate(times)}, {"classical": median_time(times)}


def shadowing(n: int, starts: int = 200) -> tuple[float, float | None]:
    """The capture rate and median time of pursuers that take the intercept heading where they can capture and the
    evader's heading elsewhere (:class:`~fuzzytorch.games.multi_pursuer.ClassicalPursuer` with ``shadow``)."""
    from fuzzytorch import rng
    from fuzzytorch.games.multi_pursuer import ClassicalPursuer, MultiPursuerGame, play
    from fuzzytorch.training.scoring import EVALUATION_SEED

    game = MultiPursuerGame(n)
    players = {**game.strategies(), **dict.fromkeys(game.pursuer_roles, ClassicalPursuer(game.speed_ratio, True))}
    times = play(game, players, rng.learner_keys(EVALUATION_SEED, starts), 1).capture_time[0].numpy()
    return capture_rate(times), median_time(times)


def best_fit(n: int, frame: str, n_mfs: int | list[int], starts: int = 400) -> tuple[float, float]:
    """What a learner's controller can express at all: the least-squares fit of a fuzzy actor's consequents (the
    learner's own sets, ``n_mfs`` on each of its inputs or one count per input,
    :func:`~fuzzytorch.agents.actor_critic.configured_inputs`) to the heading the reward asks for (the intercept
    where the pursuer can capture, the evader's heading elsewhere) over the states the shadowing pursuers visit from
    ``starts`` ring starts (not the evaluation starts), fitted around the circle (the error wrapped, refitted 30
    times); returns the fit's RMS heading error (rad) and the capture rate of ``n`` pursuers playing it over the
    evaluation starts."""
    from fuzzytorch import rng
    from fuzzytorch.agents.actor_critic import build_fuzzy_actor, configured_inputs
    from fuzzytorch.agents.facl import FACLConfig
    from fuzzytorch.games.core import wrap_angle
    from fuzzytorch.games.multi_pursuer import ClassicalPursuer, MultiPursuerGame, play
    from fuzzytorch.training.scoring import EVALUATION_SEED

    game = MultiPursuerGame(n, frame=frame)
    cfg = FACLConfig(n_mfs=n_mfs)
    space = game.observation_space("pursuer_0")
    inputs = configured_inputs(cfg, space, space.names, None)
    actor = build_fuzzy_actor(cfg, 1, torch.float64, "cpu", inputs=inputs)
    target = ClassicalPursuer(game.speed_ratio, shadow=True, frame=frame)
    players = {**game.strategies(), **dict.fromkeys(game.pursuer_roles, target)}
    keys = rng.learner_keys(EVALUATION_SEED + 1, starts)
    state, done, seen = game.reset(keys, torch.zeros(starts, dtype=torch.int64)), torch.zeros(starts, dtype=bool), []
    while not bool(done.all()):
        obs = game.observe(state)
        seen.append(torch.stack([obs[r] for r in game.pursuer_roles], 1)[~done].flatten(0, 1))
        result = game.step(state, {role: players[role](o) for role, o in obs.items()})
        state, done = result.state, done | result.terminated | result.truncated
    x = torch.cat(seen)
    want = target(x)
    with torch.no_grad():
        firing = actor(inputs(x).unsqueeze(0), return_firing=True)[1][0]  # (states, rules)
        w = torch.zeros(firing.shape[1], dtype=x.dtype)
        for _ in range(30):  # the nearest turn of each target to the fit so far, then least squares
            fitted = firing @ w
            w = torch.linalg.lstsq(firing, (fitted + wrap_angle(want - fitted)).unsqueeze(-1)).solution[:, 0]
        error = wrap_angle(firing @ w - want).square().mean().sqrt().item()
        actor.consequents.copy_(w.view(1, -1, 1))
    learned = lambda o: actor.output(inputs(o).unsqueeze(0))[0, ..., 0]  # noqa: E731
    players = {**game.strategies(), **dict.fromkeys(game.pursuer_roles, learned)}
    times = play(game, players, rng.learner_keys(EVALUATION_SEED, 200), 1).capture_time[0].numpy()
    return error, capture_rate(times)


def table(rows: list[dict]) -> str:
    """The report's table: one row per ``n``."""
    lines = ["| n | n·asin(v_p/v_e) (≥ π = 3.14?) | classical: capture rate, median time (s) | shadowing: capture "
             "rate, median time (s) | learned (final): capture rate median [min–max] over learners; median time | "
             "learners within 5 points of classical |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        head = (f"| {r['n']} | {r['cover']:.2f} ({'yes' if r['cover'] >= math.pi else 'no'}) | "
                f"{r['rate']['classical']:.3f}, {r['time']['classical']} | {r['shadow'][0]:.3f}, {r['shadow'][1]} | ")
        if "learned" not in r["rate"]:
            lines.append(head + "not trained | — |")
            continue
        learned = np.array([v for v in r["rate"]["learned"] if v is not None])
        times = [t for t in r["time"]["learned"] if t is not None]
        within = int((learned >= r["rate"]["classical"] - 0.05).sum())
        lines.append(head + f"{np.median(learned):.3f} "
                     f"[{learned.min():.3f}–{learned.max():.3f}]; {np.median(times) if times else '—'} | "
                     f"{within} of {len(learned)} |")
    return "\n".join(lines)


def sweep_figure(rows: list[dict], path: Path, overrides: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    ax.plot([r["n"] for r in rows], [r["rate"]["classical"] for r in rows], "o-", label="classical pursuers")
    ax.plot([r["n"] for r in rows], [r["shadow"][0] for r in rows], "^-.", label="shadowing pursuers")
    trained = [r for r in rows if "learned" in r["rate"]]
    ns = [r["n"] for r in trained]
    learned = [np.array([v for v in r["rate"]["learned"] if v is not None]) for r in trained]
    med = [np.median(v) for v in learned]
    ax.errorbar(ns, med, yerr=[np.subtract(med, [v.min() for v in learned]), np.subtract([v.max() for v in learned],
                                                                                         med)],
                fmt="s--", capsize=3, label=f"learned (FACL{', ' + overrides if overrides else ''}), median [min–max]")
    ax.axvline(math.pi / math.asin(1 / 1.4), color="grey", ls=":", label="n·asin(v_p/v_e) = π")
    ax.set_xlabel("pursuers n")
    ax.set_ylabel("capture rate")
    ax.set_ylim(0, 1.02)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    write_with(path, lambda file: fig.savefig(file, format="png", dpi=120))
    plt.close(fig)


def paths_figure(path: Path, n: int = 3, starts: int = 200) -> tuple[float | None, bool]:
    """The classical pursuers' game from the first evaluation start that ends in a capture and the first that ends
    in an escape, ``n`` pursuers; returns the capture's time and whether an escape was found."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fuzzytorch import rng
    from fuzzytorch.games.multi_pursuer import MultiPursuerGame, play
    from fuzzytorch.training.scoring import EVALUATION_SEED

    game = MultiPursuerGame(n)
    plays = play(game, game.strategies(), rng.learner_keys(EVALUATION_SEED, starts), 1, paths=True)
    captured, escaped = plays.capture_time[0].isfinite(), plays.escaped[0]
    picks = [("capture", int(captured.nonzero()[0])) if captured.any() else None,
             ("escape", int(escaped.nonzero()[0])) if escaped.any() else None]
    fig, axes = plt.subplots(1, 2, figsize=(9, 4.4))
    for ax, pick in zip(axes, picks, strict=True):
        if pick is None:
            ax.set_axis_off()
            continue
        kind, s = pick
        trail = plays.paths[0, s]
        for i in range(n):
            ax.plot(trail[:, i, 0], trail[:, i, 1], "-", lw=1.2, label=f"pursuer {i}")
            ax.plot(trail[0, i, 0], trail[0, i, 1], "o", color=ax.lines[-1].get_color())
        ax.plot(trail[:, n, 0], trail[:, n, 1], "k-", lw=2, label="evader")
        ax.plot(trail[0, n, 0], trail[0, n, 1], "ko")
        t = plays.capture_time[0, s].item()
        ax.set_title(f"{kind}: start {s}, " + (f"captured at {t:.1f} s" if kind == "capture" else "no pursuer can "
                                                                                                  "capture"))
        ax.set_aspect("equal")
        ax.legend(fontsize=7)
    fig.tight_layout()
    write_with(path, lambda file: fig.savefig(file, format="png", dpi=120))
    plt.close(fig)
    first = picks[0]
    return (plays.capture_time[0, first[1]].item() if first else None), picks[1] is not None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--pursuers", type=int, nargs="+", default=[2, 3, 4, 5, 6])
    parser.add_argument("--learners", type=int, default=16)
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--eager", action="store_true", help="train eagerly (train.compile=false)")
    parser.add_argument("--no-train", action="store_true")
    parser.add_argument("--fit", action="store_true", help="print the best-fit controllers' capture rates and stop")
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)  # the overrides after "--" (argparse would mix them up)
    args = parser.parse_args(argv[:cut])
    args.overrides = argv[cut + 1:]
    torch.set_num_threads(1)
    if args.fit:
        print("| n | frame | sets per input | rules | RMS heading error of the best fit (rad) | its capture rate |")
        print("|---|---|---|---|---|---|")
        for n in args.pursuers:
            for frame, n_mfs in (("absolute", 3), ("absolute", [3, 3, 7]), ("absolute", 5), ("absolute", 7),
                                 ("line_of_sight", 3), ("line_of_sight", [3, 7]), ("line_of_sight", 7)):
                error, rate = best_fit(n, frame, n_mfs)
                counts = n_mfs if isinstance(n_mfs, list) else [n_mfs] * (3 if frame == "absolute" else 2)
                rules = math.prod(counts)
                print(f"| {n} | {frame} | {n_mfs} | {rules} | {error:.3f} | {rate:.3f} |", flush=True)
        return
    rows = []
    for n in args.pursuers:
        results = train(n, args.learners, args.episodes, args.out / f"n{n}", args.overrides, not args.no_train,
                        not args.eager)
        rate, time = classical(n)
        if results is not None:
            rate, time = results["capture_rate"], results["median_capture_time_s"]
        rows.append({"n": n, "cover": n * math.asin(1 / 1.4), "rate": rate, "time": time, "shadow": shadowing(n)})
    text = table(rows)
    write_text(args.out / "multi_pursuer.md", text + "\n")
    print(text)
    sweep_figure(rows, args.out / "multi_pursuer_sweep.png", " ".join(args.overrides))
    paths_figure(args.out / "multi_pursuer_paths.png")
    print(f"figures in {args.out / 'multi_pursuer_sweep.png'} and {args.out / 'multi_pursuer_paths.png'}")


if __name__ == "__main__":
    main()
