"""The compiled engine's speed against the numpy yardstick in the same process, and its first chunk (the compile).

    python benchmarks/bench_engine.py --learners 1 1000 --method qlfis

For each learner count: one trainer of ``method`` on case 1 (selection games off, one thread, compiled), the wall
time of its first chunk (tracing and compiling, or the compile cache), then the best of three windows of the
process's CPU time (``time.process_time``: another job on the other core barely changes it) in learner-steps/s;
then the plain-numpy QLFIS of ``benchmarks/numpy_qlfis.py`` for 4000 ticks, in steps/s of CPU time, and the ratio.
Run it from two checkouts (``PYTHONPATH=<checkout>``) at the same time to compare them under the same load.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from numpy_qlfis import NumpyQLFIS  # noqa: E402

from fuzzytorch.agents import METHODS  # noqa: E402
from fuzzytorch.training.config import Config, EvalConfig, TrainConfig  # noqa: E402
from fuzzytorch.training.loop import Trainer  # noqa: E402


def engine_rate(method: str, learners: int, seconds: float) -> tuple[float, float, int]:
    """(first chunk's wall seconds, learner-steps per CPU second, the compiled code's lanes)."""
    cfg = Config(method=METHODS[method].schema(), learners=learners, eval=EvalConfig(every=0),
                 train=TrainConfig(progress=False, compile=True))
    trainer = Trainer(cfg)
    start = time.perf_counter()
    trainer.step()
    first = time.perf_counter() - start
    trainer.step()
    best = math.inf
    for _ in range(3):
        steps, start = trainer.total_steps(), time.process_time()
        while time.process_time() - start < seconds / 3 and bool(trainer.running.any()):
            trainer.step()
        best = min(best, (time.process_time() - start) / max(trainer.total_steps() - steps, 1))
    return first, 1 / best, getattr(trainer.engine, "lanes", learners)


def numpy_rate(ticks: int = 4000) -> float:
    """The numpy yardstick's steps per CPU second (one learner, case 1)."""
    start = time.process_time()
    records = NumpyQLFIS(case=1, episodes=40, eval_every=0).train(max_steps=ticks)
    return records.steps / (time.process_time() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--learners", type=int, nargs="+", default=[1, 1000])
    parser.add_argument("--method", default="qlfis", choices=sorted(METHODS))
    parser.add_argument("--seconds", type=float, default=12.0, help="CPU seconds of timed training per point")
    args = parser.parse_args()
    torch.set_num_threads(1)
    for learners in args.learners:
        first, rate, lanes = engine_rate(args.method, learners, args.seconds)
        yardstick = numpy_rate()
        print(f"{args.method} L={learners} ({lanes} lanes): first chunk {first:.1f} s wall; {rate:,.0f} "
              f"learner-steps/s (CPU); numpy yardstick {yardstick:,.0f} steps/s; ratio {rate / yardstick:.1f}x",
              flush=True)


if __name__ == "__main__":
    main()
