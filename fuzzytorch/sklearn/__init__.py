"""scikit-learn estimators on :class:`fuzzytorch.nn.TSK`: :class:`TSKClassifier` and :class:`TSKRegressor`.

Needs scikit-learn (``pip install "fuzzytorch-rl[sklearn]"``); ``import fuzzytorch`` does not import it.

The estimators are thin: ``fit`` builds a per-rule TSK (one rule per k-means cluster, widths from each cluster's
spread, HTSK firing so that many inputs do not drive every firing strength to zero), trains it with Adam on
mini-batches with early stopping on a validation split, and keeps it as ``model_``, an ordinary ``nn.Module``.
``n_learners=L`` trains ``L`` systems as one batch (the layers' learner dim): each from its own k-means seed and,
where a hyper-parameter is given as a list of ``L`` values, with its own value; the one with the lowest validation
loss is kept.

Examples::

    >>> from sklearn.datasets import load_breast_cancer
    >>> from sklearn.pipeline import make_pipeline
    >>> from sklearn.preprocessing import StandardScaler
    >>> X, y = load_breast_cancer(return_X_y=True)
    >>> model = make_pipeline(StandardScaler(), TSKClassifier(random_state=0)).fit(X[:400], y[:400])
    >>> model.score(X[400:], y[400:]) > 0.95
    True
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from sklearn.base import ClassifierMixin, RegressorMixin
from sklearn.preprocessing import LabelEncoder
from sklearn.utils.multiclass import check_classification_targets
from torch import Tensor

from ._base import _TSKEstimator, _validate_data

__all__ = ["TSKClassifier", "TSKRegressor"]


class TSKClassifier(ClassifierMixin, _TSKEstimator):
    """A TSK fuzzy classifier: one rule per k-means cluster, HTSK firing, first-order consequents giving one logit
    per class, trained on the cross-entropy with Adam and early stopping.

    Args:
        n_rules: rules ``R`` (k-means clusters; at most the number of training samples).
        order: 0 (constant consequents) or 1 (linear consequents).
        firing: ``"htsk"`` (the mean of the log-memberships: Cui, Wu & Xu 2021, fit for many inputs),
            ``"product"`` or ``"logtsk"``.
        sigma_scale: factor on the widths from each cluster's spread (> 0).
        init_consequents: ``"lstsq"`` (ridge least squares on the one-hot classes, before training) or ``"zeros"``.
        learning_rate: Adam's step size.
        batch_size: samples per mini-batch (equal batches of about this size).
        max_epochs: at most this many passes over the training split.
        patience: stop when the lowest validation loss of all learners has not improved for this many epochs
            (each learner keeps its own best epoch).
        validation_fraction: held out (stratified) for early stopping and for choosing among learners; on tiny
            data (fewer than 2 samples either side) no split is made and the training loss is monitored.
        weight_decay: factor on the squared consequent coefficients (biases excluded) added to the loss.
        ur_weight: factor on the uniform regularisation (Cui, Wu & Huang 2020) added to the loss.
        drop_rule: DropRule probability: each rule of each training sample is left out with this probability.
        n_learners: systems trained at once as one batch; the one with the lowest validation loss is kept.
            ``sigma_scale``, ``weight_decay``, ``ur_weight`` and ``drop_rule`` may each be a list of
            ``n_learners`` values, one per learner (a grid searched in one fit).
        random_state: seeds the split, the k-means starts (learner ``l`` gets its own), the batches and DropRule.
        device: where the model is trained and kept (``"cpu"``, ``"cuda"``).
        verbose: show a progress bar over the epochs.

    Attributes:
        model_: the fitted :class:`fuzzytorch.nn.TSK` (one system), outputs one logit per class.
        classes_: the class labels.
        n_features_in_, feature_names_in_: as every scikit-learn estimator.
        n_iter_: epochs run.
        best_learner_: the index of the learner kept; validation_losses_: every learner's best validation loss;
        learner_params_: every learner's per-learner hyper-parameters.

    Examples::

        >>> from sklearn.datasets import load_wine
        >>> from sklearn.pipeline import make_pipeline
        >>> from sklearn.preprocessing import StandardScaler
        >>> X, y = load_wine(return_X_y=True)
        >>> model = make_pipeline(StandardScaler(), TSKClassifier(n_learners=4, random_state=0)).fit(X, y)
        >>> model.predict_proba(X[:2]).shape
        (2, 3)
    """

    def fit(self, X: Any, y: Any) -> TSKClassifier:
        """Fit on ``X`` ``(n_samples, n_features)`` and class labels ``y`` ``(n_samples,)``."""
        X, y = _validate_data(self, X, y, dtype=[np.float64, np.float32])
        check_classification_targets(y)
        self._encoder = LabelEncoder().fit(y)
        self.classes_ = self._encoder.classes_
        if len(self.classes_) < 2:
            raise ValueError(f"TSKClassifier needs samples of at least two classes, got one class: {self.classes_[0]}")
        encoded = self._encoder.transform(y)
        self._fit(X, torch.as_tensor(encoded, dtype=torch.long), len(self.classes_), stratify=encoded)
        return self

    def partial_fit(self, X: Any, y: Any, classes: Any = None) -> TSKClassifier:
        """One epoch of mini-batch training on ``(X, y)``; the first call needs every class in ``classes`` and
        builds the system from this batch (one learner, no early stopping)."""
        first = not hasattr(self, "model_")
        X, y = _validate_data(self, X, y, dtype=[np.float64, np.float32], reset=first)
        check_classification_targets(y)
        if first:
            if classes is None:
                raise ValueError("classes must be given on the first call to partial_fit")
            self._encoder = LabelEncoder().fit(np.asarray(classes))
            self.classes_ = self._encoder.classes_
            if len(self.classes_) < 2:
                raise ValueError("TSKClassifier needs at least two classes")
        unknown = np.setdiff1d(y, self.classes_)
        if len(unknown):
            raise ValueError(f"y has classes {unknown.tolist()} that are not in classes_ {self.classes_.tolist()}")
        encoded = torch.as_tensor(self._encoder.transform(y), dtype=torch.long)
        self._partial_fit(X, encoded, len(self.classes_))
        return self

    def predict_proba(self, X: Any) -> np.ndarray:
        """Class probabilities ``(n_samples, n_classes)``: the softmax of the TSK's outputs."""
        out = self._outputs(X)
        out = np.exp(out - out.max(1, keepdims=True))
        return out / out.sum(1, keepdims=True)

    def predict(self, X: Any) -> np.ndarray:
        """The class with the largest output."""
        out = self._outputs(X)
        return self.classes_[out.argmax(1)]

    def _output_names(self, n_outputs: int) -> list[str]:
        return [f"logit({c})" for c in self.classes_]

    def _loss(self, out: Tensor, targets: Tensor) -> Tensor:
        """Cross-entropy per learner: ``out`` ``(L, B, C)``, ``targets`` ``(B,)`` -> ``(L,)``."""
        return torch.nn.functional.cross_entropy(out.transpose(1, 2), targets.expand(out.shape[0], -1),
                                                 reduction="none").mean(-1)

    def _lstsq_targets(self, targets: Tensor, n_outputs: int) -> Tensor:
        return torch.nn.functional.one_hot(targets, n_outputs).float()


class TSKRegressor(RegressorMixin, _TSKEstimator):
    """A TSK fuzzy regressor: one rule per k-means cluster, HTSK firing, first-order consequents, trained on the
    squared error (of the standardised target) with Adam and early stopping.

    The target is standardised for training and the scale folded back into the consequents, so ``model_``
    predicts in the target's own units.  Multi-output targets ``(n_samples, n_outputs)`` give one TSK output each.

    Args: as :class:`TSKClassifier` (``init_consequents="lstsq"``: ridge least squares on the target).

    Attributes:
        model_: the fitted :class:`fuzzytorch.nn.TSK` (one system).
        n_features_in_, feature_names_in_, n_iter_, best_learner_, validation_losses_, learner_params_: as
            :class:`TSKClassifier`.

    Examples::

        >>> from sklearn.datasets import load_diabetes
        >>> from sklearn.pipeline import make_pipeline
        >>> from sklearn.preprocessing import StandardScaler
        >>> X, y = load_diabetes(return_X_y=True)
        >>> model = make_pipeline(StandardScaler(), TSKRegressor(random_state=0)).fit(X[:350], y[:350])
        >>> model.score(X[350:], y[350:]) > 0.4
        True
    """

    def fit(self, X: Any, y: Any) -> TSKRegressor:
        """Fit on ``X`` ``(n_samples, n_features)`` and targets ``y`` ``(n_samples,)`` or ``(n_samples, n_outputs)``."""
        X, y = _validate_data(self, X, y, dtype=[np.float64, np.float32], multi_output=True, y_numeric=True)
        self._fit(X, self._standardised(y, reset=True), self._n_outputs, stratify=None)
        self._fold_target_scale()
        return self

    def partial_fit(self, X: Any, y: Any) -> TSKRegressor:
        """One epoch of mini-batch training on ``(X, y)``; the first call builds the system from this batch and fixes
        the target's standardisation."""
        first = not hasattr(self, "model_")
        X, y = _validate_data(self, X, y, dtype=[np.float64, np.float32], multi_output=True, y_numeric=True,
                              reset=first)
        targets = self._standardised(y, reset=first)
        if not first:
            self._fold_target_scale(inverse=True)
        self._partial_fit(X, targets, self._n_outputs)
        self._fold_target_scale()
        return self

    def predict(self, X: Any) -> np.ndarray:
        """Predictions ``(n_samples,)`` (or ``(n_samples, n_outputs)`` when fitted on a 2-d target)."""
        out = self._outputs(X)
        return out[:, 0] if self._y_1d else out

    def _standardised(self, y: np.ndarray, reset: bool) -> Tensor:
        y = np.asarray(y, dtype=np.float64)
        if reset:
            self._y_1d = y.ndim == 1
            self._n_outputs = 1 if y.ndim == 1 else y.shape[1]
        y = y.reshape(len(y), -1)
        if y.shape[1] != self._n_outputs:
            raise ValueError(f"y has {y.shape[1]} outputs, this regressor was fitted on {self._n_outputs}")
        if reset:
            self._y_mean = y.mean(0)
            scale = y.std(0)
            self._y_scale = np.where(scale > np.finfo(np.float64).eps * np.abs(self._y_mean).clip(1), scale, 1.0)
        return torch.as_tensor((y - self._y_mean) / self._y_scale, dtype=torch.float32)

    def _fold_target_scale(self, inverse: bool = False) -> None:
        """Put the target's scale and mean into ``model_``'s consequents (or take them out, ``inverse``):
        ``y = scale · y_std + mean`` is exact on the consequents because the normalised firing sums to one."""
        consequents = self.model_.consequents
        scale = torch.as_tensor(self._y_scale, dtype=consequents.dtype, device=consequents.device)
        mean = torch.as_tensor(self._y_mean, dtype=consequents.dtype, device=consequents.device)
        with torch.no_grad():
            if self.order == 0:
                consequents.copy_((consequents - mean) / scale if inverse else consequents * scale + mean)
            else:
                shift = torch.zeros_like(consequents[0])  # (O, N + 1): the mean goes on the bias only
                shift[:, -1] = mean
                scale = scale.unsqueeze(-1)
                consequents.copy_((consequents - shift) / scale if inverse else consequents * scale + shift)

    def _output_names(self, n_outputs: int) -> list[str]:
        return ["y"] if n_outputs == 1 else [f"y{k + 1}" for k in range(n_outputs)]

    def _loss(self, out: Tensor, targets: Tensor) -> Tensor:
        """Mean squared error per learner: ``out`` ``(L, B, O)``, ``targets`` ``(B, O)`` -> ``(L,)``."""
        return (out - targets).pow(2).mean((1, 2))

    def _lstsq_targets(self, targets: Tensor, n_outputs: int) -> Tensor:
        return targets

    def __sklearn_tags__(self) -> Any:
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags

    def _more_tags(self) -> dict[str, bool]:  # scikit-learn < 1.6
        return {"multioutput": True}
