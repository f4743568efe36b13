"""Every number of the Performance section, measured side by side in one run (numbers in docs/performance.md).

    python benchmarks/run.py                     # everything, ~40 min on 2 cores
    python benchmarks/run.py --quick             # fewer points, shorter timings
    python benchmarks/run.py --only ticks single
    python benchmarks/run.py --only ticks --methods qlearning dai --learners 1024

Sections (``--only``):

- ``ticks``: full training of every method the engine runs (actor, critic, traces, game, episode restarts; no
  selection games) at L = 1, 64, 1024, 4096 learners, compiled (and eager at small L): µs per tick, learner-steps/s,
  the compile's wall time, and each rate as a multiple of the numpy yardstick's (target: 200× at 1024 learners).
  One thread, as ``fuzzytorch.training.run`` does by default (``train.threads``); both thread counts from 1024 on.
- ``compile``: the compile of one configuration cold (an empty compile cache), warm in a new process (the cache
  filled) and warm in the same process (a second trainer of the same shape, as in a sweep), wall seconds.
- ``single``: ``python train.py`` (its defaults: one learner, 1000 episodes of case 1) as a whole process, cold and
  warm cache, wall and CPU seconds, against the numpy yardstick's whole process (``python
  benchmarks/numpy_qlfis.py``) and against its same work timed inside it.
- ``comparison``: the paper's comparison as ``bash scripts/comparison.sh`` (every learning method × cases 1–3, 32
  learners × 1000 episodes, and classical cases 1–2; two processes of one thread), from an empty compile cache,
  wall time against the numpy yardstick's one-learner 1000-episode run (``--comparison-episodes`` for fewer).
- ``classic``: Gymnasium's classic control in torch: a random policy's env-steps/s at 4096 envs (eager and
  compiled), where an eager Pendulum tick goes at 1024 learners (3, 5, 7 sets per input), and training on
  ``game=pendulum`` (its default method, and on the angle input θ at 9 and 15 rules) against ``qlfis_robust`` on
  the two-car game at 1024 learners.
- ``multi``: ``game=multi_pursuer`` compiled at n = 4, 16 learners, in pursuer-steps/s (learner-steps/s × n), in
  the line-of-sight frame (21 rules) and the definition's (63 rules), the pursuers stacked in one agent's call and
  played role by role, against the two-car game with the same method
  (FACL) at the same learner count, each from empty compile caches with its compile's wall time
  (``benchmarks/bench_multi.py``).
- ``scaling``: µs per learner-step against learners, rules (3, 5, 7 sets per input) and episode length; the plot
  is saved as ``benchmarks/scaling.png``.

The machine may be shared: rates are the best of a few timed windows of CPU time (``time.process_time``: what
the process itself spent, which another job on the other core barely changes) unless said otherwise, and the
compared configurations of a table are measured one right after the other.  Timings are never asserted by tests.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from numpy_qlfis import NumpyQLFIS  # noqa: E402

from fuzzytorch.agents import METHODS  # noqa: E402
from fuzzytorch.training import to_config  # noqa: E402
from fuzzytorch.training.loop import Trainer  # noqa: E402

CORES = os.cpu_count() or 1


def compose(overrides: list[str]):
    """The configuration ``python train.py <overrides>`` runs."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    from fuzzytorch.training import register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return to_config(hydra_compose("config", overrides=overrides))


def engine_methods() -> list[str]:
    """The registered methods that learn through the Trainer (and so the engine)."""
    return [name for name, m in METHODS.items() if m.builder is not None and getattr(m, "runner", None) is None]


def run_policy_threads(learners: int) -> int:
    """The thread count :func:`fuzzytorch.training.run` uses: ``train.threads``, 1 by default, any ``learners``."""
    return 1


# ---------------------------------------------------------------------------------------------- training rate
@dataclass
class Rate:
    method: str
    learners: int
    compiled: bool
    threads: int
    us_per_tick: float
    steps_per_s: float
    compile_s: float

    @property
    def us_per_learner_step(self) -> float:
        return self.us_per_tick / self.learners


def training_rate(method: str, learners: int, seconds: float, compiled: bool = True, threads: int | None = None,
                  overrides: tuple[str, ...] = (), repeats: int = 3) -> Rate:
    """Steady-state speed of training (selection games off): the best of ``repeats`` windows of CPU time."""
    threads = threads or run_policy_threads(learners)
    torch.set_num_threads(threads)
    cfg = compose([f"method={method}", f"learners={learners}", "eval.every=0", "train.progress=false",
                   f"train.compile={str(compiled).lower()}", *overrides])
    trainer = Trainer(cfg)
    start = time.perf_counter()
    trainer.step()  # compiles here
    compile_s = time.perf_counter() - start if compiled else 0.0
    trainer.step()
    best = math.inf
    for _ in range(repeats):
        steps, start = trainer.total_steps(), time.process_time()
        while time.process_time() - start < seconds / repeats and bool(trainer.running.any()):
            trainer.step()
        best = min(best, (time.process_time() - start) / max(trainer.total_steps() - steps, 1))
    return Rate(method, learners, compiled, threads, best * learners * 1e6, 1 / best, compile_s)


def fmt_rate(r: Rate, yardstick: float | None = None) -> str:
    how = "compiled" if r.compiled else "eager"
    compiled = f"  first call (compile) {r.compile_s:5.1f} s" if r.compiled else ""
    ratio = f" ({r.steps_per_s / yardstick:5.0f}× numpy)" if yardstick else ""
    return (f"  {r.method:<10} {how:<8} L={r.learners:<5} {r.threads} thr {r.us_per_tick:11.1f} µs/tick "
            f"{r.us_per_learner_step:8.3f} µs/learner-step {r.steps_per_s:12,.0f} learner-steps/s{ratio}{compiled}")


def yardstick_rate(episodes: int = 100) -> float:
    """The numpy yardstick's learner-steps per second of CPU time (one learner, case 1, no selection games)."""
    start = time.process_time()
    records = NumpyQLFIS(case=1, episodes=episodes, eval_every=0).train()
    return records.steps / (time.process_time() - start)


def section_ticks(args: argparse.Namespace, cache: dict) -> None:
    print("\n## Training speed per method (case 1; selection games off; CPU time)")
    yardstick = yardstick_rate()
    print(f"  numpy yardstick (benchmarks/numpy_qlfis.py, one learner): {yardstick:,.0f} learner-steps/s; the target "
          f"at 1024 learners is 200× that, {200 * yardstick:,.0f}", flush=True)
    cache["yardstick"] = yardstick
    for method in args.methods or engine_methods():
        for learners in args.learners:
            if learners <= 64 and method == "qlfis":
                eager = training_rate(method, learners, args.seconds, compiled=False)
                print(fmt_rate(eager), flush=True)
            rate = training_rate(method, learners, args.seconds)
            cache[(method, learners, rate.threads)] = rate
            print(fmt_rate(rate, yardstick), flush=True)
            if learners >= 1024:
                other = training_rate(method, learners, args.seconds, threads=1 if rate.threads > 1 else CORES)
                print(fmt_rate(other, yardstick), " (the other thread count)", flush=True)


# ---------------------------------------------------------------------------------------------- compile times
_PROBE = """
import sys, time, torch
sys.path.insert(0, sys.argv[1])
from fuzzytorch.training import Trainer
from fuzzytorch.training.config import Config, TrainConfig, EvalConfig
torch.set_num_threads(1)
out = []
for _ in range(int(sys.argv[2])):
    t = Trainer(Config(train=TrainConfig(progress=False, compile=True), eval=EvalConfig(every=0),
                       learners=int(sys.argv[3])))
    start = time.perf_counter()
    t.step()
    out.append(time.perf_counter() - start)
print(" ".join(f"{x:.2f}" for x in out))
"""


def cache_env(cache_dir: str) -> dict[str, str]:
    """The environment of a process whose compile caches (torch's and the engine's packages) start in ``cache_dir``."""
    return dict(os.environ, TORCHINDUCTOR_CACHE_DIR=cache_dir,
                FUZZYTORCH_COMPILE_CACHE=os.path.join(cache_dir, "fuzzytorch"))


def _compile_probe(cache_dir: str, learners: int, twice: bool) -> list[float]:
    """Wall seconds of the first chunk of one (or two) trainers of one shape, in a fresh process."""
    env = cache_env(cache_dir)
    proc = subprocess.run([sys.executable, "-c", _PROBE, str(ROOT), "2" if twice else "1", str(learners)],
                          capture_output=True, text=True, env=env, check=True)
    return [float(x) for x in proc.stdout.split()]


def section_compile(args: argparse.Namespace, cache: dict) -> None:
    print("\n## Compile time of one configuration (QLFIS, case 1; wall seconds of the first chunk)")
    for learners in args.compile_learners:
        with tempfile.TemporaryDirectory(prefix="fuzzytorch-cache-") as cache_dir:
            cold = _compile_probe(cache_dir, learners, twice=True)
            warm = _compile_probe(cache_dir, learners, twice=False)
        print(f"  L={learners:<5} cold (empty cache) {cold[0]:5.1f} s · warm, new process {warm[0]:5.1f} s · "
              f"warm, same process {cold[1]:5.1f} s", flush=True)


# ---------------------------------------------------------------------------------------------- one learner
def _process(command: list[str], env: dict[str, str]) -> tuple[float, float]:
    """``command`` as a whole process: its wall seconds and CPU seconds (user + system, its children's included)."""
    before = os.times()
    start = time.perf_counter()
    subprocess.run(command, env=env, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = os.times()
    return wall, (after.children_user - before.children_user) + (after.children_system - before.children_system)


def _train_py(overrides: list[str], cache_dir: str) -> tuple[float, float, dict]:
    with tempfile.TemporaryDirectory(prefix="fuzzytorch-run-") as out:
        wall, cpu = _process([sys.executable, str(ROOT / "train.py"), *overrides, f"hydra.run.dir={out}"],
                             cache_env(cache_dir))
        return wall, cpu, json.loads((Path(out) / "results.json").read_text())


def section_single(args: argparse.Namespace, cache: dict) -> None:
    episodes = args.single_episodes
    overrides = [f"train.episodes={episodes}", "train.progress=false"]
    print(f"\n## python train.py (one learner, {episodes} episodes of case 1), the whole process, against numpy "
          f"(load average {os.getloadavg()[0]:.1f} at the start)")
    with tempfile.TemporaryDirectory(prefix="fuzzytorch-cache-") as cache_dir:
        runs = [("cold cache", *_train_py(overrides, cache_dir)), ("warm cache", *_train_py(overrides, cache_dir))]
    # the yardstick as a whole process too: ``python benchmarks/numpy_qlfis.py`` (imports, its random numbers up
    # front, 1000 episodes with the periodic selection games)
    yard_wall, yard_cpu = _process([sys.executable, str(ROOT / "benchmarks" / "numpy_qlfis.py"),
                                    "--episodes", str(episodes)], dict(os.environ))
    print(f"  numpy yardstick, python benchmarks/numpy_qlfis.py --episodes {episodes}: {yard_wall:.1f} s in all "
          f"({yard_cpu:.1f} s CPU)", flush=True)
    for label, wall, cpu, results in runs:
        learning, compile_s, steps = results["learning_time_s"], results["compile_time_s"], results["steps"]
        print(f"  python train.py, {label}: {wall:.1f} s in all ({cpu:.1f} s CPU) = compile {compile_s:.2f} s + "
              f"training {learning:.1f} s ({steps} steps, {learning / steps * 1e6:.1f} µs a step, episode ends "
              f"included) + imports, selection games, final evaluation, logging {wall - learning - compile_s:.1f} s; "
              f"library / numpy whole process: {wall / yard_wall:.2f} wall, {cpu / yard_cpu:.2f} CPU", flush=True)
    # The two implementations follow different (equally valid) trajectories after ~1000 ticks: the yardstick plays
    # the library's number of ticks, and its selection rounds are scaled to the library's.
    steps = runs[-1][3]["steps"]
    rec = NumpyQLFIS(case=1, episodes=episodes, eval_every=25).train(max_steps=steps)
    ticks = rec.seconds - rec.eval_seconds
    rounds = max(len(rec.selection_scores), 1)
    same_work = ticks + rec.eval_seconds / rounds * (episodes // 25)
    print(f"  numpy yardstick on the same work ({rec.steps} ticks, {episodes // 25} selection rounds): "
          f"{same_work:.1f} s ({ticks / rec.steps * 1e6:.1f} µs a step); library / numpy: "
          + ", ".join(f"{label} {wall / same_work:.2f}" for label, wall, _, _ in runs)
          + f" (load average {os.getloadavg()[0]:.1f} at the end)", flush=True)


# ---------------------------------------------------------------------------------------------- the comparison
def section_comparison(args: argparse.Namespace, cache: dict) -> None:
    episodes = args.comparison_episodes
    print(f"\n## The paper's comparison: bash scripts/comparison.sh, 18 learning runs of 32 learners × {episodes} "
          "episodes and 2 classical ones, two processes of one thread, empty compile cache; against the numpy "
          "yardstick's one learner × 1000 episodes")
    with tempfile.TemporaryDirectory(prefix="fuzzytorch-cache-") as cache_dir, \
            tempfile.TemporaryDirectory(prefix="fuzzytorch-comparison-") as out:
        env = cache_env(cache_dir)
        start = time.perf_counter()
        proc = subprocess.run(["bash", str(ROOT / "scripts" / "comparison.sh"), out, f"train.episodes={episodes}"],
                              env=env, capture_output=True, text=True)
        wall = time.perf_counter() - start
        if proc.returncode:
            print(f"  comparison.sh exited {proc.returncode}: {proc.stderr.strip()[-2000:]}")
        learning = 0.0
        for path in sorted(Path(out).glob("*/results.json")):
            r = json.loads(path.read_text())
            learning += r["learning_time_s"]
            print(f"  {path.parent.name:<22} learning {r['learning_time_s']:6.1f} s, compile "
                  f"{r['compile_time_s']:5.1f} s, {r['steps']:>10,} learner-steps", flush=True)
    start = time.perf_counter()
    NumpyQLFIS(case=1, episodes=1000, eval_every=25).train()
    yardstick = time.perf_counter() - start
    print(f"  comparison.sh: {wall:.0f} s wall ({learning:.0f} s of learning over both processes); the yardstick's "
          f"1000 episodes: {yardstick:.1f} s; ratio {wall / yardstick:.1f} (target ≤ 10)")
    if episodes < 1000:  # learning grows at most linearly with the episodes (they shorten once the pursuer captures)
        bound = wall + learning / 2 * (1000 / episodes - 1)
        print(f"  at 1000 episodes at most {bound:.0f} s (the learning time × {1000 / episodes:g} on two processes): "
              f"ratio ≤ {bound / yardstick:.1f}")


# ---------------------------------------------------------------------------------------------- scaling
def section_scaling(args: argparse.Namespace, cache: dict) -> None:
    # One thread throughout: a second one helps only when the other core is idle, and costs many times over when
    # another process holds it (OpenMP workers wait on each other), which would make the curves the machine's load.
    print("\n## Scaling (QLFIS, compiled, 1 thread; µs per learner-step)")

    def rate(learners: int, overrides: tuple[str, ...] = ()) -> Rate:
        key = ("qlfis", learners, 1)
        if not overrides and key in cache:
            return cache[key]
        r = training_rate("qlfis", learners, args.seconds, threads=1, overrides=overrides)
        if not overrides:
            cache[key] = r
        return r

    by_learners = [rate(n) for n in args.scale_learners]
    print("  vs learners: " + ", ".join(f"L={r.learners}: {r.us_per_learner_step:.3f}" for r in by_learners))
    rules_l = args.rules_learners
    by_rules = [(m, rate(rules_l, (f"method.n_mfs={m}",) if m != 3 else ())) for m in (3, 5, 7)]
    print(f"  vs rules (L={rules_l}): " + ", ".join(
        f"{m} sets/input ({m**2} actor, {m**3} critic rules): {r.us_per_learner_step:.3f} (compile "
        f"{r.compile_s:.0f} s)" for m, r in by_rules))
    length_l = args.length_learners
    by_length = [(s, rate(length_l, (f"game.max_steps={s}",) if s != 600 else ())) for s in (150, 300, 600)]
    print(f"  vs episode length (L={length_l}): " + ", ".join(f"{s}: {r.us_per_learner_step:.3f}"
                                                               for s, r in by_length))
    plot(by_learners, by_rules, by_length, rules_l, length_l, ROOT / "benchmarks" / "scaling.png")
    print(f"  plot: {ROOT / 'benchmarks' / 'scaling.png'}")


def plot(by_learners: list, by_rules: list, by_length: list, rules_l: int, length_l: int, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    ax = axes[0]
    ax.loglog([r.learners for r in by_learners], [r.us_per_learner_step for r in by_learners], "o-")
    ax.set(xlabel="learners L", ylabel="µs per learner-step", title="QLFIS training vs learners")
    ax = axes[1]
    ax.plot([m**3 for m, _ in by_rules], [r.us_per_learner_step for _, r in by_rules], "o-")
    for m, r in by_rules:
        ax.annotate(f"{m} sets", (m**3, r.us_per_learner_step))
    ax.set(xlabel="critic rules (3, 5, 7 sets per input)", ylabel="µs per learner-step",
           title=f"vs rules (L={rules_l})")
    ax = axes[2]
    ax.plot([s for s, _ in by_length], [r.us_per_learner_step for _, r in by_length], "o-")
    ax.set(xlabel="episode length (steps)", ylabel="µs per learner-step", title=f"vs episode length (L={length_l})",
           ylim=(0, None))
    fig.suptitle(f"fuzzytorch QLFIS training, compiled, 1 thread of {CORES} CPU cores, torch {torch.__version__}",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------- classic control
def section_classic(args: argparse.Namespace, cache: dict) -> None:
    """Gymnasium's classic control in torch: training on ``game=pendulum`` (its default method) beside
    ``qlfis_robust`` on the two-car game, both at 1024 learners, one thread, one right after the other, and where
    the Pendulum's tick goes (its rule count: 3, 5, 7 sets per input, eager profile); and a random policy's
    env-steps/s at 4096 envs, eager (one tick a call) and compiled (``--classic-unroll`` ticks a call; 0: not
    compiled), CPU time.  Every rate also as a multiple of the numpy yardstick's learner-steps/s."""
    from bench_classic import make_ticks
    from bench_classic import rate as env_rate

    from fuzzytorch import rng
    from fuzzytorch.games.classic import GAMES

    yardstick = cache.get("yardstick") or yardstick_rate()
    cache["yardstick"] = yardstick
    learners = 1024
    print(f"\n## Classic control (1 thread, CPU time; numpy yardstick {yardstick:,.0f} learner-steps/s)")
    torch.set_num_threads(1)
    envs = 4096
    for name in ("cartpole", "pendulum", "mountain_car_continuous"):
        game = GAMES[name]()
        keys, zeros = rng.learner_keys(0, envs), torch.zeros(envs, dtype=torch.int64)
        inputs = (game.reset(keys, zeros), keys, zeros, zeros)
        speed = env_rate(make_ticks(game, 1), inputs, envs, args.seconds, clock=time.process_time)
        print(f"  random policy {name:<24} envs={envs} eager    {speed:10.3e} env-steps/s "
              f"({speed / yardstick:6.0f}× numpy)", flush=True)
        if args.classic_unroll:
            start = time.perf_counter()
            ticks = torch.compile(make_ticks(game, args.classic_unroll), fullgraph=True)
            ticks(*inputs)
            compile_s = time.perf_counter() - start
            speed = env_rate(ticks, inputs, envs * args.classic_unroll, args.seconds, clock=time.process_time)
            print(f"  random policy {name:<24} envs={envs} compiled {speed:10.3e} env-steps/s "
                  f"({speed / yardstick:6.0f}× numpy; {args.classic_unroll} ticks a call, first call (compile) "
                  f"{compile_s:.0f} s)", flush=True)
    for n_mfs in (3, 5, 7):
        profile_tick("pendulum", learners, n_mfs)
    if args.classic_unroll:
        pendulum = compose(["game=pendulum"]).method.name
        two_cars = training_rate("qlfis_robust", learners, args.seconds, threads=1)
        print(fmt_rate(two_cars, yardstick), " (two-car game, case 1)", flush=True)
        game_rate = training_rate(pendulum, learners, args.seconds, threads=1, overrides=("game=pendulum",))
        print(fmt_rate(game_rate, yardstick), " (game=pendulum, its default method)", flush=True)
        print(f"  pendulum / two-car: {game_rate.steps_per_s / two_cars.steps_per_s:.2f}x learner-steps/s", flush=True)
        for label, overrides in ANGLE_FRAMES:  # Pendulum's angle input (theta, theta_dot): fewer rules
            rate = training_rate(pendulum, learners, args.seconds, threads=1, overrides=("game=pendulum", *overrides))
            print(fmt_rate(rate, yardstick), f" (game=pendulum, {label}: {' '.join(overrides)})", flush=True)
            print(f"  pendulum ({label}) / two-car: {rate.steps_per_s / two_cars.steps_per_s:.2f}x learner-steps/s",
                  flush=True)


# game=pendulum on the angle input theta = atan2(sin, cos) and theta_dot, beside its default: 9 and 15 rules
ANGLE_FRAMES = (("theta, 3 x 3 = 9 rules", ("method.inputs=[theta,theta_dot]", "method.n_mfs=3")),
                ("theta, 5 x 3 = 15 rules", ("method.inputs=[theta,theta_dot]", "method.n_mfs=[5,3]")))


def profile_tick(game: str, learners: int, n_mfs: int, ticks: int = 20) -> None:
    """Where an eager tick of ``game=<game>`` (its default method, ``method.n_mfs``) goes at ``learners``: its µs a
    learner-step and the ops that take the most of it (torch's profiler, self CPU time)."""
    from torch.profiler import ProfilerActivity, profile

    cfg = compose([f"game={game}", f"learners={learners}", f"method.n_mfs={n_mfs}", "eval.every=0",
                   "train.progress=false", "train.compile=false"])
    trainer = Trainer(cfg)
    agent = trainer.agents[trainer.learning[0]]
    rules = agent.actor.n_rules if hasattr(agent, "actor") else agent.fis.n_rules
    trainer.step(ticks=3)  # the agent's and the game's functions, eagerly, without the engine's lane copies
    steps, start = trainer.total_steps(), time.process_time()
    trainer.step(ticks=ticks)  # timed without the profiler, which slows every op
    us = (time.process_time() - start) / max(trainer.total_steps() - steps, 1) * 1e6
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        trainer.step(ticks=ticks)
    table = sorted(prof.key_averages(), key=lambda e: -e.self_cpu_time_total)
    total = sum(e.self_cpu_time_total for e in table) or 1.0
    top = ", ".join(f"{e.key} {100 * e.self_cpu_time_total / total:.0f} %" for e in table[:6])
    print(f"  game={game} {cfg.method.name} n_mfs={n_mfs} ({rules} rules) L={learners} eager: {us:.2f} µs a "
          f"learner-step; the ops of the most self time (profiled): {top}", flush=True)


def section_multi(args: argparse.Namespace, cache: dict) -> None:
    """The multi-pursuer game's compiled speed per pursuer-step against the two-car game's (FACL, 16 learners, one
    thread, CPU time), each in a fresh process with empty compile caches; every rate beside the numpy yardstick."""
    from bench_multi import rows

    yardstick = cache.get("yardstick") or yardstick_rate()
    cache["yardstick"] = yardstick
    print(f"\n## The multi-pursuer game compiled, per pursuer-step (FACL, 16 learners, 1 thread, CPU time; numpy "
          f"yardstick {yardstick:,.0f} learner-steps/s)", flush=True)
    rows([4], 16, args.seconds, True, yardstick, ("line_of_sight", "absolute"))


SECTIONS = {"ticks": section_ticks, "compile": section_compile, "single": section_single,
            "comparison": section_comparison, "scaling": section_scaling, "classic": section_classic,
            "multi": section_multi}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer points and shorter timings")
    parser.add_argument("--only", nargs="+", choices=list(SECTIONS), default=list(SECTIONS))
    parser.add_argument("--methods", nargs="+", default=None, help="the methods of the ticks section (default: all)")
    parser.add_argument("--learners", nargs="+", type=int, default=None, help="the learner counts of the ticks section")
    parser.add_argument("--classic-unroll", type=int, default=4,
                        help="ticks per compiled call of the classic section's random policy (0: eager only, and no "
                             "compiled training rates)")
    parser.add_argument("--comparison-episodes", type=int, default=None,
                        help="episodes of each comparison run (default 1000, --quick 100)")
    args = parser.parse_args()
    if args.classic_unroll < 0:
        parser.error(f"--classic-unroll must be >= 0 (0: eager only), got {args.classic_unroll}")
    quick = args.quick
    args.seconds = 1.5 if quick else 4.5
    args.learners = args.learners or ([1, 64, 1024] if quick else [1, 64, 1024, 4096])
    args.compile_learners = [1] if quick else [1, 32, 1024]
    args.single_episodes = 200 if quick else 1000
    args.comparison_episodes = args.comparison_episodes or (100 if quick else 1000)
    args.scale_learners = [1, 64, 1024] if quick else [1, 16, 64, 256, 1024, 4096]
    args.rules_learners = 256
    args.length_learners = 64
    print(f"fuzzytorch benchmarks: {CORES} cores, torch {torch.__version__}, numpy {np.__version__}"
          f"{' (quick)' if quick else ''}")
    cache: dict = {}
    start = time.perf_counter()
    for name in args.only:
        SECTIONS[name](args, cache)
    print(f"\n(benchmarks took {time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
