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

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from sklearn.base import BaseEstimator, ClassifierMixin, RegressorMixin
from sklearn.model_selection import train_test_split
from sklearn.preprocessing import LabelEncoder
from sklearn.utils import check_random_state
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted
from torch import Tensor
from tqdm.auto import tqdm

from .nn import TSK
from .nn.init import cluster_sigmas, kmeans, lstsq_consequents
from .nn.regularization import consequent_l2, drop_rule_mask, uniform_regularization

try:  # scikit-learn >= 1.6
    from sklearn.utils.validation import validate_data as _validate_data
except ImportError:  # pragma: no cover - scikit-learn 1.3-1.5

    def _validate_data(estimator: BaseEstimator, *args: Any, **kwargs: Any) -> Any:
        return estimator._validate_data(*args, **kwargs)


__all__ = ["TSKClassifier", "TSKRegressor"]

# Hyper-parameters that may be a list of n_learners values (one per learner), with their allowed ranges.
_PER_LEARNER = {
    "sigma_scale": (0.0, math.inf, False),  # (low, high, low allowed)
    "weight_decay": (0.0, math.inf, True),
    "ur_weight": (0.0, math.inf, True),
    "drop_rule": (0.0, 1.0, True),
}


class _TSKEstimator(BaseEstimator):
    """What the classifier and the regressor share: validation, the build from data, the training loop."""

    def __init__(
        self,
        n_rules: int = 8,
        *,
        order: int = 1,
        firing: str = "htsk",
        sigma_scale: float | Sequence[float] = 1.0,
        init_consequents: str = "lstsq",
        learning_rate: float = 0.01,
        batch_size: int = 32,
        max_epochs: int = 200,
        patience: int = 20,
        validation_fraction: float = 0.1,
        weight_decay: float | Sequence[float] = 1e-4,
        ur_weight: float | Sequence[float] = 0.0,
        drop_rule: float | Sequence[float] = 0.0,
        n_learners: int = 1,
        random_state: int | np.random.RandomState | None = None,
        device: str = "cpu",
        verbose: bool = False,
    ) -> None:
        self.n_rules = n_rules
        self.order = order
        self.firing = firing
        self.sigma_scale = sigma_scale
        self.init_consequents = init_consequents
        self.learning_rate = learning_rate
        self.batch_size = batch_size
        self.max_epochs = max_epochs
        self.patience = patience
        self.validation_fraction = validation_fraction
        self.weight_decay = weight_decay
        self.ur_weight = ur_weight
        self.drop_rule = drop_rule
        self.n_learners = n_learners
        self.random_state = random_state
        self.device = device
        self.verbose = verbose

    # ------------------------------------------------------------------------------------------ hyper-parameters
    def _check_params(self) -> dict[str, Tensor]:
        """Validate every hyper-parameter; the per-learner ones as ``(L,)`` float tensors."""
        for name in ("n_rules", "max_epochs", "patience", "batch_size", "n_learners"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if self.order not in (0, 1):
            raise ValueError(f"order must be 0 or 1, got {self.order!r}")
        if self.firing not in ("product", "htsk", "logtsk"):
            raise ValueError(f"firing must be 'product', 'htsk' or 'logtsk', got {self.firing!r}")
        if self.init_consequents not in ("lstsq", "zeros"):
            raise ValueError(f"init_consequents must be 'lstsq' or 'zeros', got {self.init_consequents!r}")
        if not (isinstance(self.learning_rate, (int, float)) and self.learning_rate > 0):
            raise ValueError(f"learning_rate must be > 0, got {self.learning_rate!r}")
        if not (isinstance(self.validation_fraction, (int, float)) and 0 <= self.validation_fraction < 1):
            raise ValueError(f"validation_fraction must be in [0, 1), got {self.validation_fraction!r}")
        values = {}
        for name, (low, high, low_ok) in _PER_LEARNER.items():
            value = getattr(self, name)
            listed = np.atleast_1d(np.asarray(value, dtype=float))
            if listed.ndim != 1 or len(listed) not in (1, self.n_learners):
                raise ValueError(f"{name} must be a number or a list of n_learners={self.n_learners} numbers, "
                                 f"got {value!r}")
            if not np.all(((listed >= low) if low_ok else (listed > low)) & (listed < high)):
                bracket = "[" if low_ok else "("
                raise ValueError(f"{name} must be in {bracket}{low}, {high}), got {value!r}")
            values[name] = torch.as_tensor(np.broadcast_to(listed, (self.n_learners,)).copy(), dtype=torch.float32)
        return values

    # ----------------------------------------------------------------------------------------------- fitting
    def _fit(self, X: np.ndarray, targets: Tensor, n_outputs: int, stratify: np.ndarray | None) -> None:
        """Build and train ``n_learners`` systems on ``(X, targets)`` and keep the best as ``model_``."""
        hyper = self._check_params()
        random_state = check_random_state(self.random_state)
        seed = int(random_state.randint(np.iinfo(np.int32).max))
        device = torch.device(self.device)
        generator = torch.Generator(device=device).manual_seed(seed)
        x = torch.tensor(X, dtype=torch.float32, device=device)  # a copy: X may be read-only
        targets = targets.to(device)
        train, val = self._split(len(X), stratify, random_state)
        model = self._build(x[train], targets[train], n_outputs, self.n_learners, seed, hyper)
        learners = self.n_learners
        optimizer = torch.optim.Adam(model.parameters(), lr=self.learning_rate)
        monitor = (x[val], targets[val]) if len(val) else (x[train], targets[train])
        best_loss = torch.full((learners,), math.inf, device=device)
        best = {name: p.detach().clone() for name, p in model.named_parameters()}
        waited = 0  # epochs since the best learner last improved
        epochs = tqdm(range(self.max_epochs), desc=type(self).__name__, disable=not self.verbose)
        epoch = 0
        for epoch in epochs:  # noqa: B007 - reported as n_iter_
            self._epoch(model, optimizer, x[train], targets[train], hyper, generator)
            with torch.no_grad():
                loss = self._loss(model(monitor[0].unsqueeze(0)), monitor[1])
            improved = loss < best_loss
            waited = 0 if bool(loss.min() < best_loss.min()) else waited + 1
            best_loss = torch.where(improved, loss, best_loss)
            for name, p in model.named_parameters():  # each learner keeps its own best epoch
                keep = improved.view(-1, *([1] * (p.dim() - 1)))
                best[name] = torch.where(keep, p.detach(), best[name])
            if self.verbose:
                epochs.set_postfix(best_validation_loss=f"{best_loss.min().item():.4f}")
            if waited >= self.patience:
                break
        winner = int(best_loss.argmin())
        self.model_ = self._single(model, {name: value[winner] for name, value in best.items()})
        self.n_iter_ = epoch + 1
        self.best_learner_ = winner
        self.validation_losses_ = best_loss.cpu().numpy()
        self.learner_params_ = [{name: float(v[k]) for name, v in hyper.items()} for k in range(learners)]
        self._optimizer = None  # partial_fit starts its own

    def _split(self, n_samples: int, stratify: np.ndarray | None, random_state: np.random.RandomState
               ) -> tuple[np.ndarray, np.ndarray]:
        """Training and validation indices; no validation split (monitor the training loss) on tiny data."""
        index = np.arange(n_samples)
        n_val = math.ceil(self.validation_fraction * n_samples)
        if n_val < 2 or n_samples - n_val < 2:
            return index, index[:0]
        if stratify is not None:
            _, counts = np.unique(stratify, return_counts=True)
            if counts.min() < 2 or n_val < len(counts) or n_samples - n_val < len(counts):
                stratify = None
        train, val = train_test_split(index, test_size=n_val, stratify=stratify, random_state=random_state)
        return np.sort(train), np.sort(val)

    def _build(self, x: Tensor, targets: Tensor, n_outputs: int, learners: int, seed: int,
               hyper: dict[str, Tensor]) -> TSK:
        """A per-rule TSK with ``learners`` systems whose sets are k-means clusters of ``x``."""
        n_rules = min(self.n_rules, len(x))
        clusters = kmeans(x, n_rules, learners=learners, seed=seed)
        sigmas = cluster_sigmas(x, clusters.centers, clusters.memberships,
                                scale=hyper["sigma_scale"].to(x.device).view(-1, 1, 1))
        model = TSK(
            x.shape[-1], n_outputs, rules="per_rule", n_rules=n_rules, firing=self.firing, order=self.order,
            learners=learners, centers=clusters.centers.mT, sigmas=sigmas.mT, input_names=self._input_names(),
            output_names=self._output_names(n_outputs), device=x.device,
        )
        if self.init_consequents == "lstsq":
            with torch.no_grad():
                firing = model.firing_strengths(x.unsqueeze(0))
                model.consequents.copy_(lstsq_consequents(firing, self._lstsq_targets(targets, n_outputs), x,
                                                          order=self.order, ridge=1.0))
        return model

    def _epoch(self, model: TSK, optimizer: torch.optim.Optimizer, x: Tensor, targets: Tensor,
               hyper: dict[str, Tensor], generator: torch.Generator) -> None:
        """One pass of mini-batch Adam over ``(x, targets)`` in a random order, every learner on the same batches."""
        n_batches = max(1, round(len(x) / min(self.batch_size, len(x))))
        order = torch.randperm(len(x), generator=generator, device=x.device)
        learners = model.learners or 1
        drop = hyper["drop_rule"].to(x.device).view(-1, 1, 1)
        ur_weight = hyper["ur_weight"].to(x.device)
        decay = hyper["weight_decay"].to(x.device)
        for batch in order.tensor_split(n_batches):  # equal batches: no last one of a few samples
            xb = x[batch].unsqueeze(0)
            mask = None
            if bool((drop > 0).any()):
                mask = drop_rule_mask((learners, len(batch), model.n_rules), drop, generator=generator,
                                      device=x.device)
            out = self._as_learners(model, model(xb if model.learners else xb[0], rule_mask=mask))
            loss = self._loss(out, targets[batch]) + decay * consequent_l2(model.consequents, self.order)
            if bool((ur_weight > 0).any()):
                loss = loss + ur_weight * uniform_regularization(
                    self._as_learners(model, model.firing_strengths(xb if model.learners else xb[0])))
            optimizer.zero_grad()
            loss.sum().backward()  # the learners' parameters are disjoint: each gets its own gradient
            optimizer.step()

    @staticmethod
    def _as_learners(model: TSK, t: Tensor) -> Tensor:
        return t if model.learners else t.unsqueeze(0)

    def _single(self, model: TSK, state: dict[str, Tensor]) -> TSK:
        """One system (no learner dim) with the parameters ``state`` of one learner of ``model``."""
        single = TSK(
            model.in_features, model.out_features, rules="per_rule", n_rules=model.n_rules, firing=self.firing,
            order=self.order, centers=state["antecedent.centers"],
            sigmas=state["antecedent.sigmas"].abs().clamp_min(torch.finfo(torch.float32).tiny),  # the layer uses |σ|
            consequents=state["consequents"], input_names=model.input_names, output_names=model.output_names,
            device=state["consequents"].device,
        )
        single.load_state_dict(state, strict=False)  # the exact values, a negative σ included
        return single

    def _partial_fit(self, X: np.ndarray, targets: Tensor, n_outputs: int) -> None:
        """One epoch on ``(X, targets)``: the first call builds the system from this batch."""
        hyper = self._check_params()
        device = torch.device(self.device)
        x = torch.tensor(X, dtype=torch.float32, device=device)  # a copy: X may be read-only
        targets = targets.to(device)
        if getattr(self, "_optimizer", None) is None:
            if not hasattr(self, "model_"):
                seed = int(check_random_state(self.random_state).randint(np.iinfo(np.int32).max))
                built = self._build(x, targets, n_outputs, 1, seed, hyper)
                self.model_ = self._single(built, {name: p.detach()[0] for name, p in built.named_parameters()})
                self.n_iter_ = 0
            self._optimizer = torch.optim.Adam(self.model_.parameters(), lr=self.learning_rate)
            self._generator = torch.Generator(device=device).manual_seed(
                int(check_random_state(self.random_state).randint(np.iinfo(np.int32).max)))
        hyper = {name: value[:1] for name, value in hyper.items()}
        self._epoch(self.model_, self._optimizer, x, targets, hyper, self._generator)
        self.n_iter_ += 1

    # ------------------------------------------------------------------------------------------- prediction
    def _outputs(self, X: Any) -> np.ndarray:
        check_is_fitted(self, "model_")
        X = _validate_data(self, X, reset=False, dtype=[np.float64, np.float32])
        parameter = next(self.model_.parameters())
        with torch.no_grad():
            out = self.model_(torch.as_tensor(X, dtype=parameter.dtype, device=parameter.device))
        return out.double().cpu().numpy()

    def rules(self, precision: int = 2) -> list[str]:
        """The fitted rules in words, one a line, every output's consequent after the premise:
        ``IF x1 is about 0.52 (±0.31) AND … THEN logit(0) = …; logit(1) = …`` (:meth:`fuzzytorch.nn.TSK.rules_text`).

        Args:
            precision: decimals of every number.
        """
        check_is_fitted(self, "model_")
        per_output = [self.model_.rules_text(output=k, precision=precision) for k in range(self.model_.out_features)]
        return [first + "".join("; " + other.split(" THEN ", 1)[1] for other in others)
                for first, *others in zip(*per_output, strict=True)]

    def _input_names(self) -> list[str]:
        if hasattr(self, "feature_names_in_"):
            return [str(name) for name in self.feature_names_in_]
        return [f"x{i + 1}" for i in range(self.n_features_in_)]

    def _output_names(self, n_outputs: int) -> list[str]:
        raise NotImplementedError

    def _loss(self, out: Tensor, targets: Tensor) -> Tensor:
        raise NotImplementedError

    def _lstsq_targets(self, targets: Tensor, n_outputs: int) -> Tensor:
        raise NotImplementedError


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
