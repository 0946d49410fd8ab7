"""Training of an ANFIS like MATLAB's ``anfis`` (the paper's Table 2): hybrid (least-squares consequents plus a
premise step) or back-propagation, MATLAB's step-size rule and best-epoch selection.

Two deliberate differences: the step is measured in normalised parameter units (:func:`step_scale`), and by default
it is the trust-region Gauss-Newton step of MATLAB's length (``d = (H + lambda I)^-1 g``, ``||d|| <= step_size``,
H the Gauss-Newton matrix of the variable-projection problem in hybrid mode) rather than MATLAB's gradient step
(``direction="gradient"``). ``docs/anfis.md`` gives the reasons and the measurements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from controllers.anfis.gradient import premise_jacobian
from controllers.anfis.lstsq import ConsequentSolver
from controllers.anfis.parameters import check_inputs, check_number, check_targets
from controllers.types import ControllerConfigError

FIT_METHODS = ("hybrid", "backprop")

#: Step directions of :meth:`ANFIS.fit`: the trust-region Gauss-Newton step (default) or MATLAB's gradient step.
DIRECTIONS = ("gauss-newton", "gradient")

# Widths (a fraction of their start value) and bell slopes stay above these: a collapsing MF blows the gradient up.
_MIN_WIDTH_FRACTION = 1e-3
_MIN_SLOPE = 0.05


@dataclass(frozen=True)
class FitHistory:
    """What :meth:`ANFIS.fit` did, one entry per epoch run.

    Attributes:
        method: ``hybrid`` or ``backprop``.
        train_rmse: Training RMSE per epoch (hybrid: after the epoch's least squares, as MATLAB), (epochs_run,).
        check_rmse: Checking RMSE per epoch, or None without checking data.
        step_size: Step size (gradient: length, gauss-newton: maximum length) used after each epoch.
        best_epoch: Epoch whose parameters the model now holds (lowest checking, else training, RMSE).
        best_rmse: The RMSE that selected ``best_epoch``.
        reached_goal: True if training stopped because train RMSE <= error_goal.
    """

    method: str
    train_rmse: np.ndarray
    check_rmse: np.ndarray | None
    step_size: np.ndarray
    best_epoch: int
    best_rmse: float
    reached_goal: bool

    @property
    def epochs_run(self) -> int:
        """Number of epochs run."""
        return int(self.train_rmse.shape[0])


@dataclass(frozen=True)
class FitSettings:
    """The arguments of :meth:`ANFIS.fit` other than the data, checked (see there)."""

    epochs: int = 250
    method: str = "hybrid"
    initial_step_size: float = 0.01
    step_increase: float = 1.1
    step_decrease: float = 0.9
    error_goal: float = 0.0
    lse_ridge: float = 1e-10
    direction: str = "gauss-newton"

    def __post_init__(self) -> None:
        if self.method not in FIT_METHODS:
            raise ControllerConfigError(f"Unknown method {self.method!r}. Available: {', '.join(FIT_METHODS)}")
        if self.direction not in DIRECTIONS:
            raise ControllerConfigError(f"Unknown direction {self.direction!r}. Available: {', '.join(DIRECTIONS)}")
        epochs = self.epochs
        if isinstance(epochs, bool) or not isinstance(epochs, (int, np.integer)) or epochs < 1:
            raise ControllerConfigError(f"epochs must be an integer >= 1, got {epochs!r}")
        check_number(self.initial_step_size, "initial_step_size", lambda v: v > 0, "> 0")
        check_number(self.step_increase, "step_increase", lambda v: v >= 1, ">= 1")
        check_number(self.step_decrease, "step_decrease", lambda v: 0 < v <= 1, "in (0, 1]")
        check_number(self.error_goal, "error_goal", lambda v: v >= 0, ">= 0")
        check_number(self.lse_ridge, "lse_ridge", lambda v: v >= 0, ">= 0")

    def summary(self) -> dict[str, Any]:
        """The settings as plain JSON values (kept in the model's ``metadata["fit"]``)."""
        return {
            "epochs": int(self.epochs),
            "direction": self.direction,
            "initial_step_size": float(self.initial_step_size),
            "step_increase": float(self.step_increase),
            "step_decrease": float(self.step_decrease),
            "error_goal": float(self.error_goal),
            "lse_ridge": float(self.lse_ridge),
        }


def fit_anfis(
    model: Any, X: Any, y: Any, settings: FitSettings, X_check: Any = None, y_check: Any = None
) -> FitHistory:
    """Train ``model`` in place on (X, y), keep the best epoch's parameters and summarise in ``metadata["fit"]``."""
    n_inputs = model.n_inputs
    X = check_inputs(X, n_inputs, "X")
    y = check_targets(y, X.shape[0], "y")
    if (X_check is None) != (y_check is None):
        raise ControllerConfigError("give both X_check and y_check, or neither")
    if X_check is not None:
        X_check = check_inputs(X_check, n_inputs, "X_check")
        y_check = check_targets(y_check, X_check.shape[0], "y_check")
    history = _Training(model, X, y, settings, X_check, y_check).run()
    model.metadata["fit"] = {
        "method": settings.method,
        "n_samples": int(X.shape[0]),
        "n_check_samples": None if X_check is None else int(X_check.shape[0]),
        "epochs_run": history.epochs_run,
        "best_epoch": history.best_epoch,
        "train_rmse": float(history.train_rmse[history.best_epoch]),
        "check_rmse": None if X_check is None else float(history.check_rmse[history.best_epoch]),
        "settings": settings.summary(),
    }
    return history


class _Training:
    """One run of the training loop: the epochs, the best parameters so far and the step-size state."""

    def __init__(self, model: Any, X: np.ndarray, y: np.ndarray, settings: FitSettings, X_check, y_check) -> None:
        self.model, self.X, self.y, self.settings = model, X, y, settings
        self.X_check, self.y_check = X_check, y_check
        self.hybrid = settings.method == "hybrid"
        self.solver = ConsequentSolver(X, model.n_rules, settings.lse_ridge, model.n_mfs) if self.hybrid else None
        self.min_widths = _MIN_WIDTH_FRACTION * model._widths
        self.scale = step_scale(model, X, y, with_consequents=not self.hybrid)
        self.step = float(settings.initial_step_size)
        self.last_increase = self.last_decrease = -1
        self.train_rmse: list[float] = []
        self.check_rmse: list[float] = []
        self.steps: list[float] = []
        self.best = (math.inf, -1, model._snapshot())

    def run(self) -> FitHistory:
        """All epochs; the model ends with the best epoch's parameters."""
        settings, model = self.settings, self.model
        reached_goal = False
        for epoch in range(int(settings.epochs)):
            wbar, terms, f, yhat, error = self._evaluate(epoch)
            if self.train_rmse[-1] <= settings.error_goal:
                reached_goal = True
                break
            if epoch == settings.epochs - 1:
                break
            # This epoch's step uses the current size, adapted afterwards (anfis.c order).
            update = self._update(wbar, terms, f, yhat, error)
            if update is None:
                break
            self._apply(update)
            self.step, self.last_increase, self.last_decrease = _adapt_step(
                self.train_rmse,
                self.step,
                settings.step_increase,
                settings.step_decrease,
                self.last_increase,
                self.last_decrease,
            )
        best_rmse, best_epoch, params = self.best
        model._restore(params)
        return FitHistory(
            method=settings.method,
            train_rmse=np.asarray(self.train_rmse),
            check_rmse=np.asarray(self.check_rmse) if self.X_check is not None else None,
            step_size=np.asarray(self.steps),
            best_epoch=best_epoch,
            best_rmse=best_rmse,
            reached_goal=reached_goal,
        )

    def _evaluate(self, epoch: int) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray]:
        """The epoch's forward pass (least-squares consequents in hybrid mode), RMSEs and best-epoch bookkeeping."""
        model, X, y = self.model, self.X, self.y
        wbar, terms = model._normalised_strengths(X)
        if self.hybrid:
            model._set_consequents(self.solver.solve(wbar, y, terms["mu"]))
        f = model._rule_outputs(X)
        yhat = np.einsum("nr,nr->n", wbar, f)
        error = yhat - y
        rmse = math.sqrt(float(error @ error) / error.size)
        self.train_rmse.append(rmse)
        score = rmse
        if self.X_check is not None:
            check_error = model.predict(self.X_check) - self.y_check
            score = math.sqrt(float(check_error @ check_error) / check_error.size)
            self.check_rmse.append(score)
        if score < self.best[0]:
            self.best = (score, epoch, model._snapshot())
        self.steps.append(self.step)
        return wbar, terms, f, yhat, error

    def _update(self, wbar, terms, f, yhat, error) -> np.ndarray | None:
        """The parameter step (to subtract) in raw units, or None where the gradient vanishes or is not finite."""
        model, X = self.model, self.X
        jac = premise_jacobian(model, wbar, f, terms, yhat)
        if not self.hybrid:
            x1 = np.concatenate((X, np.ones((X.shape[0], 1))), axis=1)
            jac = np.concatenate((jac, (wbar[:, :, None] * x1[:, None, :]).reshape(X.shape[0], -1)), axis=1)
        jac *= self.scale  # d yhat / d(normalised parameter)
        grad = error @ jac
        norm = float(np.linalg.norm(grad))
        if norm == 0.0 or not math.isfinite(norm):
            return None
        if self.settings.direction == "gradient":
            return grad * (self.step / norm) * self.scale
        gauss_newton = jac.T @ jac
        if self.hybrid:
            # The consequents are re-solved for every premise (variable projection): model the
            # residual's change after that re-solve, i.e. J projected off the regressor's range (Kaufman).
            gauss_newton -= self.solver.projected_gram(self.solver.regressor_t_dot(jac))
        return _trust_region_step(np.linalg.eigh(gauss_newton), grad, self.step) * self.scale

    def _apply(self, update: np.ndarray) -> None:
        """Move the premise (and in backprop mode the consequents) by ``-update``, keeping MFs from collapsing."""
        model = self.model
        centers, widths, slopes, consequents = model._centers, model._widths, model._slopes, model._consequents
        n_m = centers.size
        centers = centers - update[:n_m]
        widths = np.maximum(widths - update[n_m : 2 * n_m], self.min_widths)
        if slopes is not None:
            slopes = np.maximum(slopes - update[2 * n_m : 3 * n_m], _MIN_SLOPE)
        if not self.hybrid:
            consequents = consequents - update[-consequents.size :].reshape(consequents.shape)
        model._restore((centers, widths, slopes, consequents))


def step_scale(model: Any, X: np.ndarray, y: np.ndarray, with_consequents: bool) -> np.ndarray:
    """Per-parameter unit of the training step.

    Centres and widths of input i in half input i's training range, bell slopes as they are and (backprop) the
    consequents as if inputs and output were rescaled to [-1, 1].
    """
    low, high = X.min(axis=0), X.max(axis=0)
    half = np.where(high > low, (high - low) / 2.0, 1.0)
    mf_input = model._mf_input
    parts = [half[mf_input], half[mf_input]]
    if model._slopes is not None:
        parts.append(np.ones(mf_input.size))
    if with_consequents:
        y_span = float(y.max() - y.min())
        y_half = y_span / 2.0 if y_span > 0 else 1.0
        per_rule = np.append(y_half / half, y_half)
        parts.append(np.tile(per_rule, model.n_rules))
    return np.concatenate(parts)


def _trust_region_step(eig: tuple[np.ndarray, np.ndarray], grad: np.ndarray, radius: float) -> np.ndarray:
    """Minimiser d (to subtract) of 0.5 d^T H d - g^T d over ||d|| <= radius, H = V diag(s) V^T from ``eig = (s, V)``.

    ``d = (H + lambda I)^-1 g``, lambda by Newton's method on 1/||d(lambda)|| - 1/radius (More & Sorensen).
    """
    s, v = eig
    s = np.maximum(s, 0.0)
    g = v.T @ grad
    lam = 1e-12 * float(s[-1]) if s[-1] > 0 else 0.0
    if lam == 0.0:
        return grad * (radius / float(np.linalg.norm(grad)))
    for _ in range(100):
        inv = 1.0 / (s + lam)
        d = g * inv
        length = float(np.linalg.norm(d))
        if length <= radius * (1.0 + 1e-6):
            break
        lam += length * length * (length / radius - 1.0) / float(d @ (d * inv))
    return v @ d


def _adapt_step(
    errors: list[float], step: float, increase: float, decrease: float, last_increase: int, last_decrease: int
) -> tuple[float, int, int]:
    """MATLAB's anfis step-size rule after the error of epoch len(errors) - 1."""
    k = len(errors) - 1
    if k < 4:
        return step, last_increase, last_decrease
    e = errors[-5:]
    # anfis.c checks one phase of the oscillation: up, down, up, down.
    if k - last_decrease >= 4 and decrease != 1 and e[0] < e[1] > e[2] < e[3] > e[4]:
        return step * decrease, last_increase, k
    if k - last_increase >= 4 and increase != 1 and e[0] > e[1] > e[2] > e[3] > e[4]:
        return step * increase, k, last_decrease
    return step, last_increase, last_decrease
