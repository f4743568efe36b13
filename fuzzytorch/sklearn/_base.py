"""The estimators' shared base: validation of the hyper-parameters, the per-learner batch, training with early
stopping (see :mod:`fuzzytorch.sklearn`)."""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from sklearn.base import BaseEstimator
from sklearn.model_selection import train_test_split
from sklearn.utils import check_random_state
from sklearn.utils.validation import check_is_fitted
from torch import Tensor
from tqdm.auto import tqdm

from ..nn import TSK
from ..nn.init import cluster_sigmas, kmeans, lstsq_consequents
from ..nn.regularization import consequent_l2, drop_rule_mask, uniform_regularization

try:  # scikit-learn >= 1.6
    from sklearn.utils.validation import validate_data as _validate_data
except ImportError:  # pragma: no cover - scikit-learn 1.3-1.5

    def _validate_data(estimator: BaseEstimator, *args: Any, **kwargs: Any) -> Any:
        return estimator._validate_data(*args, **kwargs)


# Hyper-parameters that may be a list of n_learners values (one per learner), with their allowed ranges.
_PER_LEARNER = {
    "sigma_scale": (0.0, math.inf, False),  # (low, high, low allowed)
    "weight_decay": (0.0, math.inf, True),
    "ur_weight": (0.0, math.inf, True),
    "drop_rule": (0.0, 1.0, True),
}


def _is_real(value: Any) -> bool:
    """A real number (numpy's included, ``np.float32(0.01)`` from a grid), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _as_tensors(values: dict[str, np.ndarray]) -> dict[str, Tensor]:
    """The per-learner hyper-parameters as the ``(L,)`` float32 tensors the training loop uses."""
    return {name: torch.as_tensor(value, dtype=torch.float32) for name, value in values.items()}


def _training_tensor(X: np.ndarray, device: torch.device) -> Tensor:
    """``X`` as the float32 tensor training uses (a copy: ``X`` may be read-only), refused with a ``ValueError`` when
    its squared spread overflows float32 (k-means, the widths and the least squares would give inf and NaN)."""
    x = torch.tensor(X, dtype=torch.float32, device=device)
    if not bool(torch.isfinite((x - x.mean(0)).pow(2).sum(-1)).all()):
        raise ValueError(f"X has values up to {float(np.abs(X).max()):.3g}: too large for float32 training (their "
                         "squares overflow); scale it first, e.g. make_pipeline(StandardScaler(), ...)")
    return x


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
    def _check_params(self) -> dict[str, np.ndarray]:
        """Validate every hyper-parameter; the per-learner ones as ``(L,)`` float64 arrays (the values given)."""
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
        if not (_is_real(self.learning_rate) and self.learning_rate > 0):
            raise ValueError(f"learning_rate must be > 0, got {self.learning_rate!r}")
        if not (_is_real(self.validation_fraction) and 0 <= self.validation_fraction < 1):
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
            values[name] = np.broadcast_to(listed, (self.n_learners,)).copy()
        return values

    # ----------------------------------------------------------------------------------------------- fitting
    def _fit(self, X: np.ndarray, targets: Tensor, n_outputs: int, stratify: np.ndarray | None) -> None:
        """Build and train ``n_learners`` systems on ``(X, targets)`` and keep the best as ``model_``."""
        given = self._check_params()
        hyper = _as_tensors(given)
        random_state = check_random_state(self.random_state)
        seed = int(random_state.randint(np.iinfo(np.int32).max))
        device = torch.device(self.device)
        generator = torch.Generator(device=device).manual_seed(seed)
        x = _training_tensor(X, device)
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
        self.learner_params_ = [{name: float(v[k]) for name, v in given.items()} for k in range(learners)]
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
            if mask is not None and not model.learners:
                mask = mask[0]  # a single system (partial_fit's) takes (B, R)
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
        hyper = _as_tensors(self._check_params())
        device = torch.device(self.device)
        x = _training_tensor(X, device)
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
            big = float(torch.finfo(parameter.dtype).max)  # beyond it the cast gives inf; the layer saturates anyway
            out = self.model_(torch.as_tensor(np.clip(X, -big, big), dtype=parameter.dtype, device=parameter.device))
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
