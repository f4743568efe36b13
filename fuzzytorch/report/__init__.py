"""Tables and figures of a sweep: the paper's Tables I–VII and Figs. 6–13, ours beside the paper's.

``python -m fuzzytorch.report <sweep dir> [--out DIR]`` reads every ``results.json`` under the sweep directory (a
Hydra multirun such as ``multirun/<date>/<time>/``, or any tree of run directories), with the runs' checkpoints
(``last.pt``, ``best.pt``) and TensorBoard logs, and writes ``report.md`` and its PNG figures (by default into
``<sweep dir>/report``).  What the sweep lacks (a case, a method, a checkpoint) is listed, never fatal.

Runs of the same game and method (e.g. several seeds) are pooled: their learners are counted together.  Only
finished runs (``"status": "finished"`` in ``results.json``) enter the tables and figures; a paused, interrupted or
diverged run is listed with its status and the episodes it completed, and left out (:func:`pooled` refuses it).  A
``results.json`` without a status (written before fuzzytorch recorded one) cannot tell: it is taken as finished and
marked "no status recorded" in the list of runs.

The package, by concern: :mod:`~fuzzytorch.report.runs` reads the runs and their checkpoints,
:mod:`~fuzzytorch.report.statistics` computes over learners, :mod:`~fuzzytorch.report.tables` and
:mod:`~fuzzytorch.report.figures` draw, :mod:`~fuzzytorch.report.document` puts the report together.

Definitions: :data:`fuzzytorch.report.definitions.DEFINITIONS` (also written at the end of the report).
"""

from fuzzytorch.report.cli import main
from fuzzytorch.report.definitions import DEFINITIONS
from fuzzytorch.report.document import write_report
from fuzzytorch.report.figures import figure_learning_curves, figure_memberships, figure_paths
from fuzzytorch.report.runs import (
    Checkpoints,
    RunSummary,
    classical_times,
    collect,
    fuzzy_actor,
    initial_actor,
    load_payload,
    method_label,
    methods_in,
    missing_pieces,
    pooled,
    select,
)
from fuzzytorch.report.statistics import (
    Curves,
    LearnerRef,
    curve_bands,
    evaluation_seconds,
    game_steps,
    learner_ranking,
    learning_curves,
    mean_path_distance,
    median_learner,
    path_distances,
    play,
    pool_curves,
    share_within_classical,
    smooth_records,
)
from fuzzytorch.report.tables import (
    table_capture_times,
    table_case3_capture_times,
    table_decision,
    table_learning_time,
    table_path_distances,
    table_within_classical,
)

__all__ = ["DEFINITIONS", "Checkpoints", "Curves", "LearnerRef", "RunSummary", "classical_times", "collect",
           "curve_bands", "evaluation_seconds", "figure_learning_curves", "figure_memberships", "figure_paths",
           "fuzzy_actor", "game_steps", "initial_actor", "learner_ranking", "learning_curves", "load_payload", "main",
           "mean_path_distance", "median_learner", "method_label", "methods_in", "missing_pieces", "path_distances",
           "play", "pool_curves", "pooled", "select", "share_within_classical", "smooth_records",
           "table_capture_times", "table_case3_capture_times", "table_decision", "table_learning_time",
           "table_path_distances", "table_within_classical", "write_report"]
