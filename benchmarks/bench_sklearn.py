"""fuzzytorch's scikit-learn estimators beside highFIS and scikit-learn's own models, on the same 5 folds.

    OMP_NUM_THREADS=1 python benchmarks/bench_sklearn.py      # writes benchmarks/sklearn_last_run.txt

Breast cancer (569 × 30, accuracy), wine (178 × 13, accuracy) and diabetes (442 × 10, R² of the standardised
target): scikit-learn's bundled data, 5 folds (StratifiedKFold / KFold, shuffled with seed 1) shared by every model,
every model behind a StandardScaler.  Fit time is the process's CPU time (``time.process_time``: on a machine that
others share, wall time mostly measures them) of ``fit`` (scaler included), summed over the 5 folds; every model
runs on a fold before the next fold starts, and one warm-up fit per library comes first (the first torch optimiser
in a process imports torch's compiler, ~5 s, once).  Both torch libraries run on one thread
(``torch.set_num_threads(1)``); run it with ``OMP_NUM_THREADS=1`` so that gradient boosting uses one thread too.

highFIS (GPLv3) is not a dependency of fuzzytorch: its rows appear when it can be imported, e.g. from a separate
environment (``python -m venv --system-site-packages .venv-bench && .venv-bench/bin/pip install highfis==0.36.0``,
then run this script with that environment's python); otherwise they are skipped and the script
says so.
"""

from __future__ import annotations

import argparse
import platform
import time
import warnings
from pathlib import Path

import numpy as np
import sklearn
import torch
from sklearn.base import clone
from sklearn.datasets import load_breast_cancer, load_diabetes, load_wine
from sklearn.ensemble import HistGradientBoostingClassifier, HistGradientBoostingRegressor
from sklearn.exceptions import ConvergenceWarning
from sklearn.linear_model import LogisticRegression, Ridge
from sklearn.model_selection import KFold, StratifiedKFold
from sklearn.neural_network import MLPClassifier, MLPRegressor
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from fuzzytorch.sklearn import TSKClassifier, TSKRegressor

try:
    import highfis
    from highfis import HTSKClassifier, HTSKRegressor
except ImportError:
    highfis = HTSKClassifier = HTSKRegressor = None

OUT = Path(__file__).with_name("sklearn_last_run.txt")
SEED = 0  # every model's random_state
FOLD_SEED = 1  # the folds' shuffle


def datasets() -> dict[str, tuple[np.ndarray, np.ndarray, bool]]:
    """name -> (X, y, is_classification); the diabetes target standardised."""
    bc, wine, diabetes = load_breast_cancer(), load_wine(), load_diabetes()
    y = (diabetes.target - diabetes.target.mean()) / diabetes.target.std()
    return {"breast cancer": (bc.data, bc.target, True), "wine": (wine.data, wine.target, True),
            "diabetes": (diabetes.data, y, False)}


def models(classification: bool) -> dict[str, object]:
    """Row name -> estimator (each goes behind a StandardScaler)."""
    ours, theirs = (TSKClassifier, HTSKClassifier) if classification else (TSKRegressor, HTSKRegressor)
    rules = ours().n_rules
    rows = {f"fuzzytorch {ours.__name__}()": ours(random_state=SEED),
            f"fuzzytorch {ours.__name__}(n_learners=8)": ours(n_learners=8, random_state=SEED)}
    if highfis is not None:
        rows[f"highFIS {theirs.__name__}()"] = theirs(random_state=SEED)
        rows[f"highFIS {theirs.__name__}(n_mfs={rules})"] = theirs(n_mfs=rules, random_state=SEED)
    references = ((LogisticRegression(), MLPClassifier(max_iter=1000, random_state=SEED),
                   HistGradientBoostingClassifier(random_state=SEED)) if classification else
                  (Ridge(), MLPRegressor(max_iter=1000, random_state=SEED),
                   HistGradientBoostingRegressor(random_state=SEED)))
    for model in references:
        rows[f"{type(model).__name__}({'max_iter=1000' if 'MLP' in type(model).__name__ else ''})"] = model
    return rows


def warm_up() -> None:
    """One small fit per torch library, so that no row pays the one-off imports of the first optimiser."""
    X, y = load_wine(return_X_y=True)
    TSKClassifier(max_epochs=1).fit(X, y)
    if highfis is not None:
        HTSKClassifier(epochs=1).fit(X, y)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    torch.set_num_threads(1)
    warnings.filterwarnings("ignore", category=ConvergenceWarning)
    warm_up()
    lines = [
        f"# bench_sklearn: torch {torch.__version__}, scikit-learn {sklearn.__version__}, "
        f"highFIS {highfis.__version__ if highfis is not None else 'not installed: its rows are skipped'}, "
        f"{platform.processor() or platform.machine()}, torch threads {torch.get_num_threads()}",
        "# 5 folds (shuffled, seed 1), StandardScaler in front of every model; score: accuracy (classification), "
        "R² (diabetes, target standardised); fit: CPU seconds of the process (time.process_time), summed over 5 folds",
        "",
        "| data | model | score (mean ± std over folds) | fit CPU time (s, 5 folds) |",
        "|---|---|---|---|",
    ]
    results: dict[tuple[str, str], tuple[float, float]] = {}
    for data, (X, y, classification) in datasets().items():
        folds = (StratifiedKFold if classification else KFold)(5, shuffle=True, random_state=FOLD_SEED)
        rows = models(classification)
        scores: dict[str, list[float]] = {name: [] for name in rows}
        seconds: dict[str, float] = dict.fromkeys(rows, 0.0)
        for train, test in folds.split(X, y):  # every model on a fold before the next fold: load shifts hit all
            for name, estimator in rows.items():
                pipeline = make_pipeline(StandardScaler(), clone(estimator))
                started = time.process_time()
                pipeline.fit(X[train], y[train])
                seconds[name] += time.process_time() - started
                scores[name].append(pipeline.score(X[test], y[test]))
        for name in rows:
            score = np.array(scores[name])
            results[data, name] = (score.mean(), seconds[name])
            lines.append(f"| {data} | {name} | {score.mean():.3f} ± {score.std():.3f} | {seconds[name]:.2f} |")
            print(lines[-1], flush=True)
    lines += ["", *targets(results)]
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines[-6:]))
    print(f"wrote {args.out}")


def targets(results: dict[tuple[str, str], tuple[float, float]]) -> list[str]:
    """The three targets, each as measured."""
    data_names = sorted({d for d, _ in results}, key=list(datasets()).index)
    ours = {d: next(v for (dd, n), v in results.items() if dd == d and n.endswith("()") and "fuzzytorch" in n)
            for d in data_names}
    eight = {d: next(v for (dd, n), v in results.items() if dd == d and "n_learners=8" in n) for d in data_names}
    lines = []
    time_ours = sum(v[1] for v in ours.values())
    time_eight = sum(v[1] for v in eight.values())
    lines.append(f"n_learners=8: {time_eight:.2f} s against {time_ours:.2f} s for one ({time_eight / time_ours:.2f}×; "
                 "target ≤ 2×)")
    if highfis is None:
        lines.append("highFIS not installed: no comparison with it")
        return lines
    for label in ("()", "(n_mfs="):
        theirs = {d: next(v for (dd, n), v in results.items() if dd == d and "highFIS" in n and label in n)
                  for d in data_names}
        worse = [f"{d} {ours[d][0]:.3f} < {theirs[d][0]:.3f}" for d in data_names if ours[d][0] < theirs[d][0]]
        time_theirs = sum(v[1] for v in theirs.values())
        which = "defaults" if label == "()" else "the same rule count"
        lines.append(f"against highFIS on {which}: scores " + ("all ≥ highFIS's" if not worse else
                                                                 "below highFIS's on " + "; ".join(worse))
                     + f"; fit time {time_ours:.2f} s against {time_theirs:.2f} s "
                       f"({time_ours / time_theirs:.2f}×; target ≤ 0.5×)")
    return lines


if __name__ == "__main__":
    started = time.perf_counter()
    main()
    print(f"total {time.perf_counter() - started:.0f} s")
