"""Speed of the batched classic-control games under a random policy, in env-steps per second.

    python benchmarks/bench_classic.py                   # 4096 envs, eager and compiled, the three games
    python benchmarks/bench_classic.py --envs 1024 4096 --unroll 16 --threads 2

One tick: a uniformly random action per env (counter-based, :func:`fuzzytorch.games.checks.random_actions`), one
step, and a restart of the finished games by mask (``select(done, game.reset(...), state)``), float64.  Compiled:
``torch.compile(fullgraph=True)`` of ``--unroll`` ticks in one call (the per-call floor of a compiled function is
tens of µs, so one tick a call would measure the call).  Rates are the best of five timed windows.
"""

from __future__ import annotations

import argparse
import time

import torch

from fuzzytorch import rng
from fuzzytorch.games.checks import random_actions
from fuzzytorch.games.classic import GAMES
from fuzzytorch.games.protocol import select


def make_ticks(game, ticks: int):
    """``ticks`` random-policy ticks of ``game`` as one function of (state, keys, episode, steps)."""
    def run(state, keys: torch.Tensor, episode: torch.Tensor, steps: torch.Tensor):
        for _ in range(ticks):
            result = game.step(state, random_actions(game, keys, steps, game.dtype))
            done = result.terminated | result.truncated
            episode = episode + done.to(torch.int64)
            state = select(done, game.reset(keys, episode), result.state)
            steps = steps + 1
        return state, keys, episode, steps

    return run


def rate(fn, args, env_steps_per_call: int, min_seconds: float, clock=time.perf_counter) -> float:
    """Env-steps per second: the best of five windows of at least ``min_seconds / 5`` each of ``clock`` (wall time;
    ``time.process_time``: the process's CPU time, which another job on a shared machine barely changes)."""
    args = fn(*args)
    calls = 1
    while True:
        start = clock()
        for _ in range(calls):
            args = fn(*args)
        elapsed = clock() - start
        if elapsed > min_seconds / 5:
            break
        calls *= 2
    best = elapsed
    for _ in range(4):
        start = clock()
        for _ in range(calls):
            args = fn(*args)
        best = min(best, clock() - start)
    return env_steps_per_call * calls / best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--games", nargs="+", default=list(GAMES), choices=list(GAMES))
    parser.add_argument("--envs", type=int, nargs="+", default=[4096])
    parser.add_argument("--unroll", type=int, default=4, help="ticks per compiled call")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--seconds", type=float, default=2.0, help="timed seconds per configuration")
    parser.add_argument("--no-compile", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    for name in args.games:
        game = GAMES[name]()
        for envs in args.envs:
            keys = rng.learner_keys(0, envs)
            zeros = torch.zeros(envs, dtype=torch.int64)
            inputs = (game.reset(keys, zeros), keys, zeros, zeros)
            eager = rate(make_ticks(game, 1), inputs, envs, args.seconds)
            print(f"{name:<24} envs={envs:<6} eager {eager:10.3e} env-steps/s", flush=True)
            if not args.no_compile:
                start = time.perf_counter()
                compiled = torch.compile(make_ticks(game, args.unroll), fullgraph=True)
                compiled(*inputs)
                compile_seconds = time.perf_counter() - start
                fast = rate(compiled, inputs, envs * args.unroll, args.seconds)
                print(f"{name:<24} envs={envs:<6} compiled ({args.unroll} ticks a call) {fast:10.3e} env-steps/s "
                      f"(compile {compile_seconds:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
