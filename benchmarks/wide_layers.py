"""Forward + backward time of wide TSK layers: a per-rule rule base at 100 inputs, each firing and shape.

    OMP_NUM_THREADS=1 python benchmarks/wide_layers.py

Prints the median of 20 calls (after 3 warm-up calls) of ``tsk(x).sum().backward()`` for a batch of 256 inputs.
"""

from __future__ import annotations

import statistics
import time

import torch

from fuzzytorch.nn import SHAPES, TSK


def median_seconds(tsk: TSK, x: torch.Tensor, repeats: int = 20) -> float:
    times = []
    for i in range(repeats + 3):
        start = time.perf_counter()
        tsk(x).sum().backward()
        if i >= 3:
            times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    torch.manual_seed(0)
    x = torch.randn(256, 100)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s), batch 256, 100 inputs, 64 rules")
    for firing in ("product", "htsk", "logtsk"):
        tsk = TSK(100, 1, rules="per_rule", n_rules=64, firing=firing)
        print(f"per_rule gaussian {firing:<8} order 0: {median_seconds(tsk, x) * 1e3:6.1f} ms")
    for shape in SHAPES:
        tsk = TSK(100, 2, rules="per_rule", n_rules=64, firing="htsk", membership=shape, order=1)
        print(f"per_rule {shape:<18} htsk order 1: {median_seconds(tsk, x) * 1e3:6.1f} ms")


if __name__ == "__main__":
    main()
