"""The ANFIS network (paper Sec. 3.2.1, Eqs. 24-28): parameters, inference, training and files.

Layer 1 evaluates one membership function (MF) per fuzzy set of each input, layer 2 multiplies them into the firing
strength of every rule of the full grid, layer 3 normalises, layer 4 weights the linear consequents
f_r = p_r . x + s_r and layer 5 sums. Strengths are handled in the log domain, so an input far outside the training
range gives the output of the nearest rules instead of 0/0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from controllers.anfis import fileformat
from controllers.anfis.fit import FitHistory, FitSettings, fit_anfis
from controllers.anfis.gradient import sse_gradient
from controllers.anfis.lstsq import ConsequentSolver
from controllers.anfis.parameters import (
    bell_slopes,
    centres_and_widths,
    check_inputs,
    check_mf_type,
    check_targets,
    consequent_array,
    initial_mfs,
    n_mfs_per_input,
    rule_incidence,
)
from controllers.types import ControllerConfigError

# Below this sum of firing strengths the single-sample path rescales in the log domain.
_TINY_STRENGTH_SUM = 1e-250


class ANFIS:
    """First-order Sugeno ANFIS; rules are the grid of input MFs in C order (the last input's MF varies fastest).

    Args:
        centers: MF centres per input, e.g. ``[[0, 10, 20, 30], [-30, 0, 30]]`` [input units].
        widths: MF widths per input, same shapes, > 0: sigma (``gaussian``) or a (``bell``) [input units].
        consequents: Rows ``[p_1 .. p_d, s]`` giving f_r = p . x + s (Eq. 27), (n_rules, n_inputs + 1); zeros if None.
        mf_type: One of :data:`~controllers.anfis.MF_TYPES` (default ``bell``, MATLAB genfis1's gbellmf).
        slopes: Bell slopes b per input, > 0 (default 2); only for ``bell``.
        input_names: One name per input (default ``x0``, ``x1``, ...), kept in files.
        output_name: Name of the output, kept in files.
        metadata: Free JSON-serialisable dict written by :meth:`save`.
    """

    def __init__(
        self,
        centers: Sequence[Sequence[float]],
        widths: Sequence[Sequence[float]],
        consequents: Any = None,
        *,
        mf_type: str = "bell",
        slopes: Sequence[Sequence[float]] | None = None,
        input_names: Sequence[str] | None = None,
        output_name: str = "y",
        metadata: Mapping[str, Any] | None = None,
    ) -> None:
        self._mf_type = check_mf_type(mf_type)
        c_list, w_list = centres_and_widths(centers, widths)
        s_list = bell_slopes(slopes, c_list) if self._mf_type == "bell" else None
        if s_list is None and slopes is not None:
            raise ControllerConfigError(f"slopes must be None for mf_type={mf_type!r} (only 'bell' MFs have slopes)")
        self._n_mfs = tuple(c.size for c in c_list)
        d = len(c_list)
        n_rules = math.prod(self._n_mfs)
        cons = consequent_array(consequents, n_rules, d)
        names = tuple(f"x{i}" for i in range(d)) if input_names is None else tuple(str(n) for n in input_names)
        if len(names) != d:
            raise ControllerConfigError(f"input_names needs {d} names (one per input), got {len(names)}")
        self.input_names = names
        self.output_name = str(output_name)
        self.metadata: dict[str, Any] = dict(metadata or {})
        self._centers = np.concatenate(c_list)
        self._widths = np.concatenate(w_list)
        self._slopes = None if s_list is None else np.concatenate(s_list)
        self._consequents = cons
        self._mf_input = np.repeat(np.arange(d), self._n_mfs)
        self._mf_offsets = np.concatenate(([0], np.cumsum(self._n_mfs)[:-1]))
        self._incidence = rule_incidence(self._n_mfs, self._mf_offsets)
        self._refresh()

    @classmethod
    def from_ranges(
        cls,
        ranges: Sequence[tuple[float, float]],
        n_mfs: int | Sequence[int] = 4,
        *,
        mf_type: str = "bell",
        **kwargs: Any,
    ) -> ANFIS:
        """``n_mfs`` MFs per input (an int or one per input) evenly over each (low, high), neighbours crossing at 0.5.

        ``**kwargs`` go to the constructor (consequents, input_names, ...).
        """
        check_mf_type(mf_type)
        bounds = np.asarray(ranges, dtype=float)
        if bounds.ndim != 2 or bounds.shape[1] != 2 or bounds.shape[0] == 0:
            raise ControllerConfigError(f"ranges must be one (low, high) pair per input, got shape {bounds.shape}")
        if not np.all(np.isfinite(bounds)) or np.any(bounds[:, 1] < bounds[:, 0]):
            raise ControllerConfigError(f"ranges must be finite with low <= high, got {bounds.tolist()}")
        counts = n_mfs_per_input(n_mfs, bounds.shape[0])
        mfs = [initial_mfs(lo, hi, m, mf_type) for (lo, hi), m in zip(bounds, counts)]
        return cls([c for c, _ in mfs], [w for _, w in mfs], mf_type=mf_type, **kwargs)

    @classmethod
    def from_data(
        cls,
        X: Any,
        n_mfs: int | Sequence[int] = 4,
        *,
        mf_type: str = "bell",
        y: Any = None,
        lse_ridge: float = 1e-10,
        **kwargs: Any,
    ) -> ANFIS:
        """:meth:`from_ranges` over the range of each column of X (n, n_inputs).

        With targets ``y`` (n,) the consequents start from their least-squares fit (relative ridge ``lse_ridge``).
        """
        X = check_inputs(X, None, "X")
        model = cls.from_ranges(np.stack([X.min(axis=0), X.max(axis=0)], axis=1), n_mfs, mf_type=mf_type, **kwargs)
        if y is not None:
            y = check_targets(y, X.shape[0], "y")
            solver = ConsequentSolver(X, model.n_rules, lse_ridge, model.n_mfs)
            wbar, terms = model._normalised_strengths(X)
            model._set_consequents(solver.solve(wbar, y, terms["mu"]))
        return model

    @property
    def mf_type(self) -> str:
        """``gaussian`` or ``bell``."""
        return self._mf_type

    @property
    def n_inputs(self) -> int:
        """Number of inputs d."""
        return len(self._n_mfs)

    @property
    def n_mfs(self) -> tuple[int, ...]:
        """Number of MFs of each input."""
        return self._n_mfs

    @property
    def n_rules(self) -> int:
        """Number of rules, the product of :attr:`n_mfs`."""
        return self._consequents.shape[0]

    def _split(self, flat: np.ndarray) -> list[np.ndarray]:
        return [a.copy() for a in np.split(flat, np.cumsum(self._n_mfs)[:-1])]

    @property
    def centers(self) -> list[np.ndarray]:
        """MF centres per input (copies) [input units]."""
        return self._split(self._centers)

    @property
    def widths(self) -> list[np.ndarray]:
        """MF widths per input (copies): sigma or bell a [input units]."""
        return self._split(self._widths)

    @property
    def slopes(self) -> list[np.ndarray] | None:
        """Bell slopes b per input (copies), None for Gaussian MFs."""
        return None if self._slopes is None else self._split(self._slopes)

    @property
    def consequents(self) -> np.ndarray:
        """Rule consequents [p_1 .. p_d, s], shape (n_rules, n_inputs + 1) (copy)."""
        return self._consequents.copy()

    def _refresh(self) -> None:
        """Cache what the per-sample path needs after any parameter change."""
        self._inv_widths = 1.0 / self._widths
        self._two_b = None if self._slopes is None else 2.0 * self._slopes
        self._cons_linear = np.ascontiguousarray(self._consequents[:, :-1])
        self._cons_linear_t = np.ascontiguousarray(self._consequents[:, :-1].T)
        self._cons_offset = np.ascontiguousarray(self._consequents[:, -1])

    def _set_consequents(self, consequents: np.ndarray) -> None:
        self._consequents = consequents
        self._refresh()

    def _snapshot(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
        slopes = None if self._slopes is None else self._slopes.copy()
        return self._centers.copy(), self._widths.copy(), slopes, self._consequents.copy()

    def _restore(self, params: tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]) -> None:
        self._centers, self._widths, self._slopes, self._consequents = params
        self._refresh()

    def _log_memberships(self, t: np.ndarray) -> np.ndarray:
        if self._two_b is None:
            return -0.5 * t * t
        # log(1 + |t|^(2b)) as logaddexp(0, 2b log|t|): no overflow for huge |t|, exactly 0 at t = 0.
        with np.errstate(divide="ignore", invalid="ignore"):
            return -np.logaddexp(0.0, self._two_b * np.log(np.abs(t)))

    def _predict_one(self, x: np.ndarray) -> float:
        t = (x[self._mf_input] - self._centers) * self._inv_widths
        log_strength = self._log_memberships(t) @ self._incidence
        strength = np.exp(log_strength)
        total = strength.sum()
        if total < _TINY_STRENGTH_SUM:
            strength = np.exp(log_strength - log_strength.max())
            total = strength.sum()
        # sum_r w_r (p_r . x + s_r) / sum_r w_r (Eq. 28)
        y = float((strength @ self._cons_linear @ x + strength @ self._cons_offset) / total)
        if not math.isfinite(y):
            if not np.all(np.isfinite(x)):
                raise ControllerConfigError(f"x must be finite numbers (no NaN or inf), got {x.tolist()}")
            raise ControllerConfigError(
                f"ANFIS output overflowed at x = {x.tolist()}: the rules' linear consequents times an input this large "
                "exceed the float range; evaluate within (or near) the training range"
            )
        return y

    def _normalised_strengths(self, X: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Normalised firing strengths (n, R) (Eq. 26) and the MF terms the Jacobian and the least squares reuse.

        On a full grid sum_r prod_i mu_i = prod_i sum_k mu_ik, so the row-wise outer product of each input's
        normalised memberships is Eq. 26. The terms, all (n, M): ``t`` = (x - c)/width, ``mu`` (normalised per input)
        and, for bell MFs, ``log_abs_t`` and ``u`` = |t|^(2b).
        """
        t = (X[:, self._mf_input] - self._centers) * self._inv_widths
        if self._two_b is None:
            log_mu = -0.5 * t * t
            terms = {"t": t}
        else:
            with np.errstate(divide="ignore", over="ignore"):
                log_abs_t = np.log(np.abs(t))
                u = np.exp(self._two_b * log_abs_t)
            log_mu = -np.log1p(u)
            if not np.all(np.isfinite(log_mu)):
                # u overflowed: log(1 + |t|^(2b)) as logaddexp(0, 2b log|t|), exact and finite.
                log_mu = -np.logaddexp(0.0, self._two_b * log_abs_t)
            terms = {"t": t, "log_abs_t": log_abs_t, "u": u}
        # Shift each input's log memberships by their maximum: no 0/0 far outside the range.
        log_mu -= np.maximum.reduceat(log_mu, self._mf_offsets, axis=1)[:, self._mf_input]
        mu = np.exp(log_mu)
        mu /= np.add.reduceat(mu, self._mf_offsets, axis=1)[:, self._mf_input]
        terms["mu"] = mu
        n = X.shape[0]
        wbar = mu[:, : self._n_mfs[0]]
        for start, count in zip(self._mf_offsets[1:], self._n_mfs[1:]):
            wbar = (wbar[:, :, None] * mu[:, None, start : start + count]).reshape(n, -1)
        return wbar, terms

    def _rule_outputs(self, X: np.ndarray) -> np.ndarray:
        """f_r = p_r . x + s_r for every sample and rule, shape (n, R) (Eq. 27)."""
        f = X @ self._cons_linear_t
        f += self._cons_offset
        return f

    def predict(self, x: Any) -> float | np.ndarray:
        """Network output (Eq. 28): a float for one sample (n_inputs,), an (n,) array for a batch (n, n_inputs)."""
        x = np.asarray(x, dtype=float)
        if x.ndim == 1 and x.shape[0] == len(self._n_mfs):
            return self._predict_one(x)
        X = check_inputs(x, len(self._n_mfs), "x")
        wbar, _ = self._normalised_strengths(X)
        return np.einsum("nr,nr->n", wbar, self._rule_outputs(X))

    __call__ = predict

    def sse_gradient(self, X: Any, y: Any) -> tuple[float, np.ndarray, np.ndarray]:
        """Half the sum of squared errors and its gradient (:func:`controllers.anfis.gradient.sse_gradient`)."""
        return sse_gradient(self, check_inputs(X, len(self._n_mfs), "X"), y)

    def fit(
        self,
        X: Any,
        y: Any,
        epochs: int = 250,
        method: str = "hybrid",
        initial_step_size: float = 0.01,
        step_increase: float = 1.1,
        step_decrease: float = 0.9,
        error_goal: float = 0.0,
        X_check: Any = None,
        y_check: Any = None,
        lse_ridge: float = 1e-10,
        direction: str = "gauss-newton",
    ) -> FitHistory:
        """Train in place like MATLAB's ``anfis`` (:mod:`controllers.anfis.fit`) and keep the best epoch's parameters.

        Args:
            X, y: Training inputs (n, n_inputs) and targets (n,).
            epochs: Maximum number of epochs, >= 1.
            method: ``hybrid`` (Jang's LSE + premise step) or ``backprop`` (the paper's Table 2).
            initial_step_size: Initial step length in normalised parameter units, > 0.
            step_increase, step_decrease: Step-size factors, >= 1 and in (0, 1].
            error_goal: Stop once the training RMSE is <= this, >= 0.
            X_check, y_check: Optional checking data: keep the epoch of the lowest checking RMSE.
            lse_ridge: Relative ridge of the least-squares step, >= 0.
            direction: ``gauss-newton`` (trust-region step) or ``gradient`` (MATLAB's).
        """
        settings = FitSettings(
            epochs=epochs,
            method=method,
            initial_step_size=initial_step_size,
            step_increase=step_increase,
            step_decrease=step_decrease,
            error_goal=error_goal,
            lse_ridge=lse_ridge,
            direction=direction,
        )
        return fit_anfis(self, X, y, settings, X_check, y_check)

    def to_dict(self, metadata: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The JSON document :meth:`save` writes (``metadata`` merged over :attr:`metadata`)."""
        return fileformat.to_dict(self, metadata)

    def save(self, path: str | Path, metadata: Mapping[str, Any] | None = None) -> None:
        """Write the parameters as readable JSON, ``metadata`` merged over :attr:`metadata`."""
        fileformat.save(self, path, metadata)

    @classmethod
    def from_dict(cls, doc: Any, source: str = "<dict>") -> ANFIS:
        """Rebuild a model from :meth:`to_dict` output; ANFISFormatError names ``source``."""
        return fileformat.from_dict(cls, doc, source)

    @classmethod
    def load(cls, path: str | Path) -> ANFIS:
        """Read a file written by :meth:`save`; ANFISFormatError names the file and what is wrong."""
        return fileformat.load(cls, path)

    def __repr__(self) -> str:
        mfs = "x".join(str(m) for m in self._n_mfs)
        return f"ANFIS(inputs={list(self.input_names)}, n_mfs={mfs}, rules={self.n_rules}, mf_type={self._mf_type!r})"
