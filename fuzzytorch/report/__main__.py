"""``python -m fuzzytorch.report <sweep dir> [--out DIR]`` (see :mod:`fuzzytorch.report.cli`)."""

from fuzzytorch.report.cli import main

raise SystemExit(main())
