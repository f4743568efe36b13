"""The command line, ``python -m fuzzytorch.report <sweep dir> [--out DIR]``: write the report of a sweep."""

from __future__ import annotations

import argparse
import sys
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
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        print(f"python -m fuzzytorch.report: --out {args.out} is not a directory", file=sys.stderr)
        return 2
    try:
        print(write_report(args.sweep_dir, args.out))
    except OSError as error:  # a link planted in the report folder, a full disk, a parent that is a file
        print(f"python -m fuzzytorch.report: cannot write the report: {error}", file=sys.stderr)
        return 2
    return 0

