"""How the defaults of fuzzytorch's TSKClassifier / TSKRegressor were chosen: candidates scored on data that the
benchmark (bench_sklearn.py: breast cancer, wine, diabetes) never uses.

    python benchmarks/choose_defaults.py [--task classification|regression] [--round 1|2]

Tuning data: digits (1797 × 64, 10 classes; scikit-learn's bundled), iris (150 × 4) and two synthetic problems shaped
like the benchmark's (make_classification: 500 × 30, two classes; 180 × 13, three classes) for the classifier;
make_friedman1 (400 × 10) and make_regression (400 × 10, 5 informative) for the regressor.  3 folds (seed 0),
StandardScaler in front, one torch thread.  Prints each candidate's mean score per data set and over all of them
(round 1: a grid; round 2: single changes to the defaults that round 1 chose).
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np
import torch
from sklearn.datasets import load_digits, load_iris, make_classification, make_friedman1, make_regression
from sklearn.model_selection import KFold, StratifiedKFold, cross_validate
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from fuzzytorch.sklearn import TSKClassifier, TSKRegressor


def classification_data() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    return {
        "digits": load_digits(return_X_y=True),
        "iris": load_iris(return_X_y=True),
        "synthetic 500x30": make_classification(500, 30, n_informative=8, random_state=0),
        "synthetic 180x13": make_classification(180, 13, n_informative=5, n_classes=3, random_state=0),
    }


def regression_data() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    friedman = make_friedman1(400, 10, noise=1.0, random_state=0)
    linear = make_regression(400, 10, n_informative=5, noise=30.0, random_state=0)
    return {name: (X, (y - y.mean()) / y.std()) for name, (X, y) in
            {"friedman1 400x10": friedman, "regression 400x10": linear}.items()}


# Round 1: a grid over the rule count, the batch, the consequents' decay and their start (lr 0.01, patience 20,
# validation_fraction 0.2, sigma_scale 1).  Round 2: single changes to round 1's choice.
ROUND_1 = [{**dict(zip(("n_rules", "batch_size", "weight_decay", "init_consequents"), values, strict=True)),
            "validation_fraction": 0.2}
           for values in itertools.product([8, 16, 32], [32, 64], [1e-4, 1e-2], ["lstsq", "zeros"])]
ROUND_1_CHOICE = {"n_rules": 8, "batch_size": 32, "weight_decay": 1e-4, "init_consequents": "lstsq",
                  "validation_fraction": 0.2}
ROUND_2 = [ROUND_1_CHOICE, *({**ROUND_1_CHOICE, **change} for change in (
    {"sigma_scale": 2.0}, {"ur_weight": 1.0}, {"validation_fraction": 0.1}, {"learning_rate": 0.03}))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", choices=["classification", "regression"], default="classification")
    parser.add_argument("--round", type=int, choices=[1, 2], default=1)
    args = parser.parse_args()
    torch.set_num_threads(1)
    classification = args.task == "classification"
    data = classification_data() if classification else regression_data()
    estimator = TSKClassifier if classification else TSKRegressor
    folds = (StratifiedKFold if classification else KFold)(3, shuffle=True, random_state=0)
    print("| candidate | " + " | ".join(data) + " | mean | fit s |\n|---|" + "---|" * (len(data) + 2))
    for params in ROUND_1 if args.round == 1 else ROUND_2:
        scores, fit = [], 0.0
        for X, y in data.values():
            cv = cross_validate(make_pipeline(StandardScaler(), estimator(random_state=0, **params)), X, y, cv=folds)
            scores.append(cv["test_score"].mean())
            fit += cv["fit_time"].sum()
        changed = {k: v for k, v in params.items() if args.round == 1 or ROUND_1_CHOICE.get(k) != v}
        print(f"| {changed or 'round 1 choice'} | " + " | ".join(f"{s:.3f}" for s in scores)
              + f" | {np.mean(scores):.3f} | {fit:.1f} |", flush=True)


if __name__ == "__main__":
    started = time.perf_counter()
    main()
    print(f"total {time.perf_counter() - started:.0f} s")
