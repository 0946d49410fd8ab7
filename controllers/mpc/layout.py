"""Sparsity pattern and constant values of the MPC's condensed QP (paper Eqs. 19-21 plus the slack rows).

Decision variables ``[dU; eps]``: the N_c increments of ``u_hat`` per wheel (``n_u = n N_c``), then eps. Rows: N_c
blocks of wheel-speed limits (Eq. 18, the block-triangular Gamma), N_c blocks of rate limits (Eq. 20), four rows per
predicted step (``|e_x,i|, |e_y,i| <= eps + c``) and the bounds of eps. Every structural non-zero is stored, so
OSQP's value updates always have the same length and (CSC) order.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from controllers.mpc.config import MPCConfig


def upper_csc_order(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of the upper triangle of an n x n matrix in CSC order."""
    r, c = np.tril_indices(n)
    return c, r


class QPLayout:
    """Index structure of the condensed QP for ``n_wheels`` inputs and the horizons of ``config``.

    Attributes:
        n, m: Number of decision variables (n_u + 1) and of constraint rows.
        n_inputs: n_u = n_wheels N_c.
        r_slack, r_eps: First slack row and the row of eps's own bounds.
        p_base, a_base: Values of P (r on dU, rho on eps) and A (Gamma, rate rows, eps column) independent of the
            reference.
        a_slack_pos, a_slack_src: Positions of the slack rows' dU entries in A's values and their flat index into
            Theta (3 N_p x n_u).
        lo, hi: Bounds independent of the reference: +-inf except 0 <= eps <= eps_max.
    """

    def __init__(self, n_wheels: int, config: MPCConfig) -> None:
        Np, Nc = config.prediction_horizon, config.control_horizon
        self.n_wheels = n_wheels
        self.n_inputs = nu = n_wheels * Nc
        self.n = nu + 1
        self._layout_hessian(config)
        self._layout_constraints(Np, Nc)
        self.lo = np.full(self.m, -np.inf)
        self.hi = np.full(self.m, np.inf)
        self.lo[self.r_eps], self.hi[self.r_eps] = 0.0, config.slack_max

    def _layout_hessian(self, config: MPCConfig) -> None:
        """P: the dense upper triangle over dU, then rho on eps."""
        nu = self.n_inputs
        prow, pcol = upper_csc_order(nu)
        self.p_diag = np.flatnonzero(prow == pcol)
        self.p_nnz = prow.size + 1
        self.p_indptr = np.concatenate([[0], np.cumsum(np.arange(1, nu + 1)), [self.p_nnz]])
        self.p_indices = np.concatenate([prow, [nu]])
        self.p_base = np.zeros(self.p_nnz)
        self.p_base[self.p_diag] = config.input_rate_weight
        self.p_base[-1] = config.slack_weight_rho

    def _layout_constraints(self, Np: int, Nc: int) -> None:
        """A: input limits, rate limits, slack rows, eps bounds (see the module docstring)."""
        nu, nw, n = self.n_inputs, self.n_wheels, self.n
        n_slack = 4 * Np  # |e_x| and |e_y|, each an upper and a lower row, per predicted step
        r_rate = nu
        self.r_slack = 2 * nu
        self.r_eps = self.r_slack + n_slack
        self.m = m = self.r_eps + 1
        mask = np.zeros((m, n), dtype=bool)
        value = np.zeros((m, n))
        block = np.arange(nu) // nw
        wheel = np.arange(nu) % nw
        gamma = (block[:, None] >= block[None, :]) & (wheel[:, None] == wheel[None, :])
        mask[:nu, :nu] = gamma
        value[:nu, :nu] = gamma
        mask[r_rate : self.r_slack, :nu] = np.eye(nu, dtype=bool)
        value[r_rate : self.r_slack, :nu] = np.eye(nu)
        # e_i (i = 1..N_p) depends on the increments of steps 0..min(i, N_c)-1 (causality).
        slack_rows = np.arange(n_slack)
        step_i = slack_rows // 4 + 1
        comp = (slack_rows // 2) % 2
        sign = np.where(slack_rows % 2 == 0, -1.0, 1.0)  # upper row: e - eps <= c; lower row: e + eps >= -c
        causal = np.arange(nu)[None, :] < nw * np.minimum(step_i, Nc)[:, None]
        mask[self.r_slack : self.r_eps, :nu] = causal
        mask[self.r_slack : self.r_eps, nu] = True
        value[self.r_slack : self.r_eps, nu] = sign
        mask[self.r_eps, nu] = True
        value[self.r_eps, nu] = 1.0
        cols, rows = np.nonzero(mask.T)  # column-major = CSC order
        self.a_indices = rows
        self.a_indptr = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=n))])
        self.a_nnz = rows.size
        self.a_base = value[rows, cols]
        in_slack = (rows >= self.r_slack) & (rows < self.r_eps) & (cols < nu)
        self.a_slack_pos = np.flatnonzero(in_slack)
        theta_row = 3 * (step_i - 1) + comp  # row of Theta for each slack row
        self.a_slack_src = theta_row[rows[in_slack] - self.r_slack] * nu + cols[in_slack]

    def hessian(self, values: np.ndarray) -> sp.csc_matrix:
        """P (upper triangle, CSC) with the given values in the pattern's order."""
        return sp.csc_matrix((values, self.p_indices, self.p_indptr), shape=(self.n, self.n))

    def constraints(self, values: np.ndarray) -> sp.csc_matrix:
        """A (CSC) with the given values in the pattern's order."""
        return sp.csc_matrix((values, self.a_indices, self.a_indptr), shape=(self.m, self.n))
