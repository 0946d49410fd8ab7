"""Analytic derivatives of the ANFIS output: the premise Jacobian (for the gradient and J^T J) and the consequent
gradient."""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.anfis.parameters import check_targets


def sse_gradient(model: Any, X: np.ndarray, y: Any) -> tuple[float, np.ndarray, np.ndarray]:
    """``(E, premise_gradient, consequent_gradient)`` of ``model`` on (X, y), E = 0.5 sum (yhat - y)^2.

    The premise gradient is flat (dE/dcentres, dE/dwidths, for bell dE/dslopes, each in MF order); the consequent
    gradient has the consequents' shape.
    """
    y = check_targets(y, X.shape[0], "y")
    wbar, terms = model._normalised_strengths(X)
    f = model._rule_outputs(X)
    yhat = np.einsum("nr,nr->n", wbar, f)
    error = yhat - y
    return (
        0.5 * float(error @ error),
        error @ premise_jacobian(model, wbar, f, terms, yhat),
        consequent_gradient(X, error, wbar),
    )


def premise_jacobian(
    model: Any, wbar: np.ndarray, f: np.ndarray, terms: dict[str, np.ndarray], yhat: np.ndarray
) -> np.ndarray:
    """d yhat_n / d(premise parameter), (n, P), in the flat premise order, from the values of a forward pass.

    ``wbar`` (Eq. 26), ``f`` (Eq. 27), ``terms`` (of ``model._normalised_strengths``) and ``yhat`` (Eq. 28).
    """
    n_mfs, offsets = model.n_mfs, model._mf_offsets
    d_log_mu = _output_by_log_membership(terms["mu"], f, yhat, n_mfs, offsets)
    inv_w = model._inv_widths
    t = terms["t"]
    n, n_m = t.shape
    if model._two_b is None:
        # log mu = -t^2/2, t = (x - c)/sigma: d/dc = t/sigma, d/dsigma = t^2/sigma.
        jac = np.empty((n, 2 * n_m))
        d_t = np.multiply(d_log_mu, t * inv_w, out=jac[:, :n_m])
        np.multiply(d_t, t, out=jac[:, n_m:])
        return jac
    # log mu = -log(1 + u), u = |t|^(2b): d/da = 2b (1-mu)/a,
    # d/dc = 2b (1-mu) / (t a), d/db = -2 (1-mu) ln|t|; all 0 at t = 0.
    with np.errstate(divide="ignore"):
        one_minus_mu = 1.0 / (1.0 + 1.0 / terms["u"])  # u / (1 + u): 0 at u = 0, 1 at u = inf
    jac = np.zeros((n, 3 * n_m))
    nonzero = t != 0
    d_a = np.multiply(d_log_mu, one_minus_mu, out=jac[:, n_m : 2 * n_m])
    np.divide(d_a, t, out=jac[:, :n_m], where=nonzero)
    np.multiply(d_a, terms["log_abs_t"], out=jac[:, 2 * n_m :], where=nonzero)
    two_b_over_a = model._two_b * inv_w
    jac[:, : 2 * n_m] *= np.tile(two_b_over_a, 2)
    jac[:, 2 * n_m :] *= -2.0
    return jac


def _output_by_log_membership(
    mu: np.ndarray, f: np.ndarray, yhat: np.ndarray, n_mfs: tuple[int, ...], offsets: np.ndarray
) -> np.ndarray:
    """d yhat / d(log mu_m), (n, M): mu_m (sum over the other inputs' memberships of f - yhat), one einsum per input."""
    n = mu.shape[0]
    d = len(n_mfs)
    f_grid = f.reshape((n,) + n_mfs)
    mus = [mu[:, lo : lo + m] for lo, m in zip(offsets, n_mfs)]
    d_log_mu = np.empty_like(mu)
    for i, (lo, m) in enumerate(zip(offsets, n_mfs)):
        operands: list[Any] = [f_grid, [0, *range(1, d + 1)]]
        for j in range(d):
            if j != i:
                operands += [mus[j], [0, j + 1]]
        marginal = np.einsum(*operands, [0, i + 1]) if d > 1 else f_grid
        np.multiply(mus[i], marginal - yhat[:, None], out=d_log_mu[:, lo : lo + m])
    return d_log_mu


def consequent_gradient(X: np.ndarray, error: np.ndarray, wbar: np.ndarray) -> np.ndarray:
    """dE/d(consequents) for E = 0.5 sum error^2, shape (R, n_inputs + 1): [dE/dp_1 .. dE/dp_d, dE/ds]."""
    weighted = wbar * error[:, None]
    return np.concatenate((weighted.T @ X, weighted.sum(axis=0)[:, None]), axis=1)
