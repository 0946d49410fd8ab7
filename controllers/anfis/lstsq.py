"""Least squares of the rule consequents for a fixed premise (Jang's forward pass), guarded for ill-conditioning.

The consequents enter the output linearly (paper Eq. 28), so for a fixed premise they solve a ridge-regularised
least-squares problem, here through the normal equations when that is accurate and through QR otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

# scipy.linalg is imported where a fit needs it: evaluating a trained ANFIS never loads it.

_QR_BLOCK = 32  # block size of LAPACK dgeqrt
# The normal equations are used only when the scaled Gram matrix's reciprocal condition estimate is at least this
# (cond(A) <~ 3e6) and one refinement step changes the solution by at most _GRAM_MAX_CORRECTION relative.
_GRAM_MIN_RCOND = 1e-13
_GRAM_MAX_CORRECTION = 1e-3


class ConsequentSolver:
    """min ||A theta - y||^2 + lambda ||theta||^2 for A = [wbar_r * (x~, 1)], inputs x~ rescaled to [-1, 1].

    Cholesky of the Jacobi-scaled Gram matrix plus one refinement step when well conditioned, else Householder QR
    of [A, y; sqrt(lambda) I, 0].

    Args:
        X: Training inputs, (n, d) [input units].
        n_rules: Number of rules R.
        ridge: Relative ridge, lambda = ridge * mean squared column norm, >= 0.
        n_mfs: MFs per input of the grid; with it the Gram matrix comes from its Kronecker structure.
    """

    def __init__(self, X: np.ndarray, n_rules: int, ridge: float, n_mfs: Sequence[int] | None = None) -> None:
        n, d = X.shape
        low, high = X.min(axis=0), X.max(axis=0)
        self._mid = (low + high) / 2.0
        self._half = np.where(high > low, (high - low) / 2.0, 1.0)
        self._z = np.empty((n, d + 1))
        self._z[:, :d] = (X - self._mid) / self._half
        self._z[:, d] = 1.0
        self._shape = (n, d, n_rules)
        self._ridge = ridge
        p = n_rules * (d + 1)
        self._a = np.empty((n, p))
        self._a_valid = False
        self._wbar = np.empty((n, n_rules))
        self._gram_index = None if n_mfs is None else _kron_gram_index((d + 1,) + tuple(n_mfs))
        self._qr_buf: np.ndarray | None = None
        # Factor of the last solve: (upper R, column scale) with
        # R^T R = S (A^T A + lambda I) S, S = diag(scale) (S = I after QR).
        self._factor: tuple[np.ndarray, np.ndarray | None] | None = None
        self.used_qr = 0  # solves that fell back to QR

    def _build_regressor(self) -> np.ndarray:
        if not self._a_valid:
            n, d, n_rules = self._shape
            # Column order (input term k, rule r): each block a[:, k, :] = wbar * z_k is contiguous.
            np.multiply(self._z[:, :, None], self._wbar[:, None, :], out=self._a.reshape(n, d + 1, n_rules))
            self._a_valid = True
        return self._a

    def regressor_t_dot(self, v: np.ndarray) -> np.ndarray:
        """A^T v for the last :meth:`solve`'s regressor A, v (n,) or (n, k), without forming A."""
        if self._a_valid:
            return self._a.T @ v
        n, d, n_rules = self._shape
        if v.ndim == 1:
            return (self._wbar.T @ (self._z * v[:, None])).T.ravel()
        k = v.shape[1]
        total = None
        for rows in _row_blocks(n):  # keeps the (rows, (d + 1) k) temporary in cache
            zv = (self._z[rows, :, None] * v[rows, None, :]).reshape(-1, (d + 1) * k)
            block = self._wbar[rows].T @ zv
            total = block if total is None else total.__iadd__(block)
        return total.reshape(n_rules, d + 1, k).transpose(1, 0, 2).reshape(-1, k)

    def _regressor_dot(self, theta: np.ndarray) -> np.ndarray:
        """A theta without forming A."""
        if self._a_valid:
            return self._a @ theta
        n, d, n_rules = self._shape
        return np.einsum("nr,nr->n", self._wbar, self._z @ theta.reshape(d + 1, n_rules))

    def projected_gram(self, b: np.ndarray) -> np.ndarray:
        """B^T (A^T A + lambda I)^-1 B for the last solve's factor, B = A^T J (p, k).

        J^T J minus this is the Gauss-Newton matrix of the residual after the consequents are re-solved.
        """
        from scipy.linalg import solve_triangular

        r, col_scale = self._factor
        rhs = b if col_scale is None else b * col_scale[:, None]
        w = solve_triangular(r, rhs, trans="T", lower=False, check_finite=False)
        return w.T @ w

    def solve(self, wbar: np.ndarray, y: np.ndarray, mu: np.ndarray | None = None) -> np.ndarray:
        """Consequents for strengths ``wbar`` (n, R); ``mu`` (n, M), whose grid product wbar is, speeds up the Gram."""
        n, d, n_rules = self._shape
        p = n_rules * (d + 1)
        self._wbar = wbar
        self._a_valid = False
        if mu is None or self._gram_index is None:
            a = self._build_regressor()
            gram = a.T @ a
        else:
            gram = self._kron_gram(mu)
        diag = gram.diagonal().copy()
        lam = max(self._ridge * float(diag.sum()) / p, np.finfo(float).tiny)
        theta = self._solve_gram(gram, diag, lam, y)
        if theta is None:
            self.used_qr += 1
            theta = self._solve_qr(self._build_regressor(), lam, y)
        theta = theta.reshape(d + 1, n_rules).T
        # Back to raw inputs: p~ . (x - mid)/half + s~ = (p~/half) . x + (s~ - p~ . mid/half)
        linear = theta[:, :d] / self._half
        return np.concatenate((linear, (theta[:, d] - linear @ self._mid)[:, None]), axis=1)

    def _kron_gram(self, mu: np.ndarray) -> np.ndarray:
        """A^T A from the row-wise Kronecker structure A_n = z_n (x) mu_1n (x) ... (x) mu_dn.

        Entry ((k, i..), (l, j..)) is sum_n z_k z_l prod_f mu_f,i_f mu_f,j_f: one product over the unordered index
        pairs of each factor, then a gather.
        """
        index, pairs, bounds = self._gram_index
        total = None
        for rows in _row_blocks(mu.shape[0]):
            factors = [self._z[rows]] + [mu[rows, lo:hi] for lo, hi in bounds]
            sym = [f[:, ia] * f[:, ib] for f, (ia, ib) in zip(factors, pairs)]
            left = sym[0]
            for part in sym[1:-1]:
                left = (left[:, :, None] * part[:, None, :]).reshape(left.shape[0], -1)
            block = sym[-1].T @ left
            total = block if total is None else total.__iadd__(block)
        return total.ravel()[index]

    def _solve_gram(self, gram: np.ndarray, diag: np.ndarray, lam: float, y: np.ndarray) -> np.ndarray | None:
        from scipy.linalg import lapack

        p = gram.shape[0]
        scale = 1.0 / np.sqrt(diag + lam)
        gram *= scale[:, None]
        gram *= scale[None, :]
        gram.flat[:: p + 1] = (diag + lam) * scale * scale  # = 1
        anorm = float(np.abs(gram).sum(axis=0).max())
        chol, info = lapack.dpotrf(gram, lower=0, clean=0, overwrite_a=1)
        if info != 0:
            return None
        rcond, info = lapack.dpocon(chol, anorm, uplo="U")
        if info != 0 or not rcond >= _GRAM_MIN_RCOND:
            return None

        def gram_solve(rhs: np.ndarray) -> np.ndarray:
            u, _ = lapack.dpotrs(chol, rhs * scale, lower=0)
            return u * scale

        theta = gram_solve(self.regressor_t_dot(y))
        # One refinement step, residual from A itself: a large correction means the normal equations were too
        # inaccurate, so QR decides.
        correction = gram_solve(self.regressor_t_dot(y - self._regressor_dot(theta)) - lam * theta)
        theta += correction
        if not np.all(np.isfinite(theta)):
            return None
        if np.linalg.norm(correction) > _GRAM_MAX_CORRECTION * np.linalg.norm(theta):
            return None
        self._factor = (chol, scale)
        return theta

    def _solve_qr(self, a: np.ndarray, lam: float, y: np.ndarray) -> np.ndarray:
        from scipy.linalg import lapack, solve_triangular

        n, p = a.shape
        if self._qr_buf is None:
            # Stored transposed in C order: buf.T is the Fortran-ordered matrix LAPACK factorises in place.
            self._qr_buf = np.empty((p + 1, n + p))
        buf = self._qr_buf
        buf[:p, :n] = a.T
        buf[p, :n] = y
        buf[:, n:] = 0.0
        buf[np.arange(p), n + np.arange(p)] = math.sqrt(lam)
        qr, _, info = lapack.dgeqrt(min(_QR_BLOCK, p + 1), buf.T, overwrite_a=1)
        if info != 0:
            raise RuntimeError(f"LAPACK dgeqrt failed with info={info}")
        self._factor = (qr[:p, :p], None)
        return solve_triangular(qr[:p, :p], qr[:p, p], check_finite=False)


_ROW_BLOCK = 512


def _row_blocks(n: int) -> list[slice]:
    return [slice(lo, min(lo + _ROW_BLOCK, n)) for lo in range(0, n, _ROW_BLOCK)]


def _kron_gram_index(sizes: tuple[int, ...]) -> tuple[np.ndarray, list, list]:
    """Gather index of :meth:`ConsequentSolver._kron_gram` for factor sizes (d + 1, m_1, .., m_d)."""
    pairs, pair_ids = [], []
    for m in sizes:
        ia, ib = np.triu_indices(m)
        ids = np.empty((m, m), dtype=np.intp)
        ids[ia, ib] = ids[ib, ia] = np.arange(ia.size)
        pairs.append((ia, ib))
        pair_ids.append(ids)
    cols = np.indices(sizes).reshape(len(sizes), -1)  # multi-index of each regressor column
    flat = np.zeros((cols.shape[1], cols.shape[1]), dtype=np.intp)
    for f, ids in enumerate(pair_ids[:-1]):
        flat = flat * pairs[f][0].size + ids[cols[f][:, None], cols[f][None, :]]
    # The product is computed as (last factor's pairs) x (the others'): entry (v, u).
    n_u = math.prod(p[0].size for p in pairs[:-1])
    flat = pair_ids[-1][cols[-1][:, None], cols[-1][None, :]] * n_u + flat
    ends = np.cumsum(sizes[1:])
    bounds = list(zip(ends - np.asarray(sizes[1:]), ends))
    return flat, pairs, bounds
