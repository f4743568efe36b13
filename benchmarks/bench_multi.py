"""Compiled training speed of ``game=multi_pursuer`` per pursuer-step, against the two-car game with the same method.

    python benchmarks/bench_multi.py                          # n = 4, 16 learners: two-car, stacked, per role
    python benchmarks/bench_multi.py --pursuers 4 6 --skip-per-role --frames line_of_sight absolute
    python benchmarks/run.py --only multi                     # the same, as a section of the benchmarks

Each configuration trains in a fresh process with empty compile caches (torch's and the engine's packages), one
thread, selection games off: the first chunk's wall time (the compile, cold) and the best of three windows of CPU
time afterwards.  A multi-pursuer learner-step moves ``n`` pursuers, each its own FACL learner, so its pursuer-steps
are learner-steps × ``n``; the two-car game's learner-step is one learning pursuer's (case 1, FACL).  "stacked" is
the tick as the trainer builds it (the ``n`` pursuers in one ``act`` and one ``learn`` over ``n · L`` lanes:
:class:`~fuzzytorch.training.tick.Tick`); "per role" the same tick with ``stack=False`` (one ``act`` and ``learn``
per pursuer, as before the stacking; the engine's key names which roles a call serves, and each configuration
runs on caches of its own anyway, so every row is a cold compile).  The
multi-pursuer game runs in the line-of-sight frame with 3·7 sets (21 rules: the README's configuration that meets
the capture target) or, ``--frames absolute``, the definition's frame with its 3·3·7 sets (63 rules).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MULTI = {"line_of_sight": ("game=multi_pursuer", "game.frame=line_of_sight", "method.n_mfs=[3,7]"),
         "absolute": ("game=multi_pursuer", "game.frame=absolute")}  # (the tuning's 3·3·7 sets)

_PROBE = """
import functools, json, sys
sys.path.insert(0, sys.argv[1]); sys.path.insert(0, sys.argv[1] + "/benchmarks")
import run
from fuzzytorch.training import loop
from fuzzytorch.training.tick import Tick
args = json.loads(sys.argv[2])
if not args["stack"]:  # the tick of one act and one learn per role
    loop.Tick = functools.partial(Tick, stack=False)
rate = run.training_rate("facl", args["learners"], args["seconds"], threads=1, overrides=tuple(args["overrides"]))
print(json.dumps({"steps_per_s": rate.steps_per_s, "compile_s": rate.compile_s}))
"""


def measure(overrides: list[str], learners: int, seconds: float, stack: bool = True) -> dict:
    """``{"steps_per_s", "compile_s"}`` of FACL with ``overrides`` in a fresh process with empty compile caches."""
    with tempfile.TemporaryDirectory(prefix="fuzzytorch-cache-") as cache:
        env = dict(os.environ, TORCHINDUCTOR_CACHE_DIR=cache, FUZZYTORCH_COMPILE_CACHE=os.path.join(cache, "ft"),
                   OMP_NUM_THREADS="1")
        spec = json.dumps({"learners": learners, "seconds": seconds, "stack": stack, "overrides": overrides})
        out = subprocess.run([sys.executable, "-c", _PROBE, str(ROOT), spec], capture_output=True, text=True,
                             env=env)
    if out.returncode:  # the child's traceback, not only its exit status
        raise RuntimeError(f"the measurement of {overrides} (stack={stack}) failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def tick_ops(overrides: list[str], learners: int, stack: bool = True) -> int:
    """The operations one tick of FACL with ``overrides`` traces to (``make_fx``'s call nodes): the graph the engine
    compiles, once per tick of its loop."""
    import torch
    from torch.fx.experimental.proxy_tensor import make_fx

    sys.path.insert(0, str(ROOT / "benchmarks"))
    import run

    from fuzzytorch.training.loop import Trainer
    from fuzzytorch.training.tick import Tick

    trainer = Trainer(run.compose(["method=facl", f"learners={learners}", "eval.every=0", "train.progress=false",
                                   "train.compile=false", *overrides]))
    tick = Tick(trainer.game, trainer.agents, return_role=trainer.return_role, stack=stack)
    graph = make_fx(tick)(trainer.tick_state(), torch.ones(learners, dtype=torch.bool))
    return sum(1 for node in graph.graph.nodes if node.op == "call_function")


def rows(pursuers: list[int], learners: int, seconds: float, per_role: bool, yardstick: float,
         frames: tuple[str, ...] = ("line_of_sight",)) -> list[str]:
    """The lines of the table: the two-car game, then each frame and ``n`` stacked (and per role), each beside the
    yardstick."""
    two = measure(["game=case1"], learners, seconds)
    lines = [f"  two-car game (case 1) FACL  L={learners:<3} {two['steps_per_s']:10,.0f} learner-steps/s "
             f"({two['steps_per_s'] / yardstick:5.2f}× numpy); first call (compile, cold) {two['compile_s']:6.1f} s; "
             f"a tick traces to {tick_ops(['game=case1'], learners)} ops"]
    print(lines[-1], flush=True)
    for frame, n in ((frame, n) for frame in frames for n in pursuers):
        for stack in (True, False) if per_role else (True,):
            r = measure([*MULTI[frame], f"game.pursuers={n}"], learners, seconds, stack)
            pursuer_steps = r["steps_per_s"] * n
            lines.append(f"  multi_pursuer {frame:<13} n={n} {'stacked ' if stack else 'per role'} L={learners:<3} "
                         f"{r['steps_per_s']:10,.0f} learner-steps/s = {pursuer_steps:10,.0f} pursuer-steps/s "
                         f"({pursuer_steps / two['steps_per_s']:4.2f}× the two-car game, "
                         f"{pursuer_steps / yardstick:5.2f}× numpy); first call (compile, cold) "
                         f"{r['compile_s']:6.1f} s; a tick traces to "
                         f"{tick_ops([*MULTI[frame], f'game.pursuers={n}'], learners, stack)} ops")
            print(lines[-1], flush=True)
    return lines


def main() -> None:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import run

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pursuers", nargs="+", type=int, default=[4])
    parser.add_argument("--frames", nargs="+", choices=list(MULTI), default=["line_of_sight"])
    parser.add_argument("--learners", type=int, default=16)
    parser.add_argument("--seconds", type=float, default=4.5, help="CPU seconds of timed windows per configuration")
    parser.add_argument("--skip-per-role", action="store_true", help="only the stacked tick (the per-role compile "
                        "of n = 4 takes minutes)")
    args = parser.parse_args()
    if any(n < 1 for n in args.pursuers) or args.learners < 1 or args.seconds <= 0:
        parser.error("--pursuers and --learners must be >= 1 and --seconds > 0")
    yardstick = run.yardstick_rate()
    print(f"numpy yardstick (benchmarks/numpy_qlfis.py, one learner): {yardstick:,.0f} learner-steps/s", flush=True)
    rows(args.pursuers, args.learners, args.seconds, not args.skip_per_role, yardstick, tuple(args.frames))


if __name__ == "__main__":
    main()
