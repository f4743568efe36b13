"""The command line, ``python -m fuzzytorch.report <sweep dir> [--out DIR]``: write the report of a sweep."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from fuzzytorch.report.document import write_report


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m fuzzytorch.report <sweep dir> [--out DIR]``."""
    parser = argparse.ArgumentParser(prog="python -m fuzzytorch.report",
                                     description="Tables and figures of a sweep, ours beside the paper's.")
    parser.add_argument("sweep_dir", type=Path, help="a sweep (or run) directory holding results.json files")
    parser.add_argument("--out", type=Path, default=None, help="output directory (default: <sweep_dir>/report)")
    args = parser.parse_args(argv)
    if not args.sweep_dir.is_dir():
        parser.error(f"not a directory: {args.sweep_dir}")
    print(write_report(args.sweep_dir, args.out))
    return 0

