"""fuzzytorch.sklearn: scikit-learn's estimator checks, a learning check, the learner batch, Pipeline, GridSearchCV."""

import contextlib
import io
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("sklearn")

from sklearn.datasets import load_breast_cancer, load_diabetes, load_wine
from sklearn.model_selection import GridSearchCV, StratifiedKFold, cross_val_score, train_test_split
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.utils.estimator_checks import parametrize_with_checks

from fuzzytorch.sklearn import TSKClassifier, TSKRegressor

# The checks fit dozens of times on tiny data: 10 epochs (after the least-squares start) pass their accuracy checks.
QUICK = {"max_epochs": 10, "random_state": 0}


@parametrize_with_checks([TSKClassifier(**QUICK), TSKRegressor(**QUICK)])
def test_scikit_learn_estimator_checks(estimator, check):
    check(estimator)


def scaled_split(load, seed=0, **kwargs):
    X, y = load(return_X_y=True)
    return train_test_split(X, y, test_size=0.25, random_state=seed, **kwargs)


def test_readme_example_learns_breast_cancer_held_out():
    """The README's example: the defaults on a held-out quarter of breast cancer, printed as the README shows."""
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    section = readme[readme.index("### Estimators for scikit-learn, sets from data"):]
    code = re.search(r"```python\n(.*?)```", section, flags=re.S).group(1)
    shown = re.search(r"```text\n(.*?)```", section, flags=re.S).group(1).splitlines()
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), {})
    printed = out.getvalue().splitlines()
    accuracy = float(printed[0].split()[-1])
    assert accuracy >= 0.93  # LogisticRegression: 0.958 on this split; the majority class 0.63
    assert accuracy == pytest.approx(float(shown[0].split()[-1]), abs=0.015)  # one sample of 143 either way
    assert printed[1].startswith("IF x1 is about ") and shown[1].startswith("IF x1 is about ")


@pytest.mark.slow
def test_defaults_learn_breast_cancer_5_fold():
    X, y = load_breast_cancer(return_X_y=True)
    model = make_pipeline(StandardScaler(), TSKClassifier(random_state=0))
    scores = cross_val_score(model, X, y, cv=StratifiedKFold(5, shuffle=True, random_state=2))
    assert scores.mean() >= 0.95  # LogisticRegression: 0.97-0.98


def test_regressor_learns_diabetes_in_the_targets_units():
    X_train, X_test, y_train, y_test = scaled_split(load_diabetes)
    model = make_pipeline(StandardScaler(), TSKRegressor(random_state=0)).fit(X_train, y_train)
    assert model.score(X_test, y_test) >= 0.2  # Ridge: 0.36 on this split (a hard one: 5-fold R² 0.48)
    assert abs(model.predict(X_test).mean() - y_train.mean()) < 0.2 * y_train.std()  # the target's mean folded in


def test_n_learners_keeps_the_best_on_validation_and_it_is_that_learners_system():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(300, 4))
    y = X @ np.array([1.0, -2.0, 0.5, 0.0]) + 0.05 * rng.normal(size=300)
    # zero order: learner 1's huge weight decay pins every consequent to 0 (the mean), so learner 0 must be kept,
    # and the system kept is the one a fit with learner 0's settings alone gives
    grid = TSKRegressor(order=0, n_learners=2, weight_decay=[0.0, 1e4], init_consequents="zeros", max_epochs=40,
                        random_state=0)
    grid.fit(X, y)
    assert grid.best_learner_ == 0 == int(np.argmin(grid.validation_losses_))
    assert grid.validation_losses_[1] > 0.5 > 10 * grid.validation_losses_[0]
    assert [p["weight_decay"] for p in grid.learner_params_] == [0.0, 1e4]
    alone = TSKRegressor(order=0, weight_decay=0.0, init_consequents="zeros", max_epochs=40, random_state=0).fit(X, y)
    assert np.allclose(grid.predict(X), alone.predict(X), atol=1e-3)
    seeds = TSKClassifier(n_learners=4, max_epochs=10, random_state=0).fit(*load_wine(return_X_y=True))
    assert seeds.best_learner_ == int(np.argmin(seeds.validation_losses_))
    assert len(set(np.round(seeds.validation_losses_, 6))) == 4  # four different starts


def test_pipeline_and_grid_search():
    X, y = load_wine(return_X_y=True)
    search = GridSearchCV(make_pipeline(StandardScaler(), TSKClassifier(max_epochs=30, random_state=0)),
                          {"tskclassifier__n_rules": [2, 8]}, cv=3).fit(X, y)
    assert search.best_params_["tskclassifier__n_rules"] in (2, 8)
    assert search.best_score_ > 0.9
    assert search.best_estimator_[-1].model_.n_rules == search.best_params_["tskclassifier__n_rules"]


def test_partial_fit_improves_and_keeps_the_system():
    X_train, X_test, y_train, y_test = scaled_split(load_breast_cancer)
    scaler = StandardScaler().fit(X_train)
    X_train, X_test = scaler.transform(X_train), scaler.transform(X_test)
    model = TSKClassifier(init_consequents="zeros", random_state=0)
    model.partial_fit(X_train, y_train, classes=[0, 1])
    first = model.score(X_test, y_test)
    system = model.model_
    for _ in range(5):
        model.partial_fit(X_train, y_train)
    assert model.model_ is system and model.n_iter_ == 6
    assert model.score(X_test, y_test) >= max(first, 0.93)
    with pytest.raises(ValueError, match="classes must be given on the first call"):
        TSKClassifier().partial_fit(X_train, y_train)
    regressor = TSKRegressor(random_state=0)
    Xd, yd = load_diabetes(return_X_y=True)
    Xd = StandardScaler().fit_transform(Xd)
    for _ in range(3):
        regressor.partial_fit(Xd, yd)
    assert regressor.score(Xd, yd) > 0.4


def test_rules_name_the_inputs_and_every_class():
    X, y = load_wine(return_X_y=True)
    model = TSKClassifier(n_rules=3, max_epochs=5, random_state=0).fit(StandardScaler().fit_transform(X), y)
    lines = model.rules()
    assert len(lines) == 3
    assert all(line.startswith("IF x1 is ") and " AND x13 is " in line for line in lines)
    assert all(line.count(" THEN ") == 1 and "logit(0) = " in line and "; logit(2) = " in line for line in lines)


@pytest.mark.parametrize(("params", "match"), [
    ({"n_rules": 0}, "n_rules must be an integer >= 1"),
    ({"order": 2}, "order must be 0 or 1"),
    ({"firing": "min"}, "firing must be 'product', 'htsk' or 'logtsk'"),
    ({"validation_fraction": 1.0}, r"validation_fraction must be in \[0, 1\)"),
    ({"drop_rule": 1.0}, r"drop_rule must be in \[0.0, 1.0\)"),
    ({"n_learners": 2, "weight_decay": [0.1, 0.2, 0.3]}, "weight_decay must be a number or a list of n_learners=2"),
    ({"sigma_scale": 0.0}, r"sigma_scale must be in \(0.0, inf\)"),
])
def test_clear_errors_name_the_parameter(params, match):
    X, y = load_wine(return_X_y=True)
    with pytest.raises(ValueError, match=match):
        TSKClassifier(**params).fit(X, y)


def test_import_fuzzytorch_does_not_import_sklearn():
    code = "import sys, fuzzytorch, fuzzytorch.nn, fuzzytorch.nn.init; print('sklearn' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() \
        == "False"
