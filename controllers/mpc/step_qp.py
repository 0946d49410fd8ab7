"""The values of one step's QP (paper Eqs. 16-21), written into buffers allocated once.

OSQP copies what it is given, so every step writes its QP values into the same
preallocated arrays, with no scipy.sparse and the same floating-point
operations, in the same order, as plain freshly-allocating expressions would
use. Views into the buffers (the slack rows interleave upper and lower rows,
so their bounds are strided views in the order of the errors
``[e_x,1, e_y,1, e_x,2, ...]``) are fixed at construction.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from controllers.mpc.layout import QPLayout
from controllers.mpc.tables import ReferenceTables
from controllers.se2 import wrap_angle
from controllers.types import ControllerError

__all__ = ["QPValues", "StepQP"]


class QPValues(NamedTuple):
    """The values of one step's QP plus what the step needs to interpret its solution.

    Attributes:
        j: Reference sample the model is linearised at.
        q: Weight ratio of Q_i = diag(q, q, 1).
        e_lin: Predicted errors at dU = 0 w.r.t. the linearisation trajectory, (3 N_p,).
        uhat_prev: u_hat(k-1) = u(k-1) - u_r,j-1 [rad/s], (n,).
        qvec, lo, hi, px, ax: OSQP's q, l, u and the values of P and A (CSC order).
    """

    j: int
    q: float
    e_lin: np.ndarray
    uhat_prev: np.ndarray
    qvec: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    px: np.ndarray
    ax: np.ndarray


class StepQP:
    """Preallocated buffers of the per-step QP values and the arithmetic that fills them.

    Args:
        layout: The QP's index structure.
        prediction_horizon: N_p.
        slack_max: eps_max, the bound of the slack [m] (Eq. 31).
    """

    def __init__(self, layout: QPLayout, prediction_horizon: int, slack_max: float) -> None:
        Np, nu, nw = prediction_horizon, layout.n_inputs, layout.n_wheels
        m = layout.m
        self._slack_max = slack_max
        self._qvec = np.zeros(layout.n)
        self._chi = np.zeros(3 + nw)
        self._buf_bounds = np.empty((2, m))  # [l; u]
        self._buf_lo, self._buf_hi = self._buf_bounds
        self._buf_px = np.empty(layout.p_nnz)
        self._buf_e = np.empty(3 * Np)  # e_lin, the error at dU = 0 w.r.t. the linearisation trajectory
        self._buf_E = np.empty(3 * Np)  # E = e_lin - target (only when there is a target)
        self._buf_qE = np.empty(3 * Np)  # Q E
        self._buf_tmp = np.empty(3 * Np)
        self._buf_shift = np.empty(nu)  # u_hat(k-1) repeated over the N_c blocks
        self._shift_blocks = self._buf_shift.reshape(-1, nw)
        self._qvec_du = self._qvec[:-1]
        self._chi_e, self._chi_u = self._chi[:3], self._chi[3:]
        self._bounds_in = self._buf_bounds[:, :nu]
        self._hi_slack = self._buf_hi[layout.r_slack : layout.r_eps : 2].reshape(Np, 2)
        self._lo_slack = self._buf_lo[layout.r_slack + 1 : layout.r_eps : 2].reshape(Np, 2)
        self._e_xy = self._buf_e.reshape(Np, 3)[:, :2]
        self._E_xy = self._buf_E.reshape(Np, 3)[:, :2]
        self._tmp_xy = self._buf_tmp.reshape(Np, 3)[:, :2]
        views = (
            (self._hi_slack, self._buf_hi),
            (self._lo_slack, self._buf_lo),
            (self._shift_blocks, self._buf_shift),
            (self._buf_lo, self._buf_bounds),
            (self._buf_hi, self._buf_bounds),
        )
        for view, base in views:
            if not np.shares_memory(view, base):
                raise ControllerError("internal: a step buffer view is a copy")
        # Q_i = diag(q, q, 1) stacked, rebuilt only when q changes.
        self._qdiag = np.ones(3 * Np)
        self._qdiag_q: float | None = None

    def assemble(
        self, tab: ReferenceTables, j: int, target: np.ndarray | None, pose: np.ndarray, u_prev: np.ndarray, q: float
    ) -> QPValues:
        """The QP at linearisation sample j from the measured pose and u(k-1) (valid until the next call).

        Args:
            tab: Tables of the current reference.
            j: Linearisation sample.
            target: Time-indexed reference minus the linearisation trajectory,
                (3 N_p,), or None where it is zero.
            pose: Measured pose [x, y, phi] [m, m, rad], float64 (3,).
            u_prev: u(k-1) [rad/s], (n,).
            q: Weight ratio of Q_i = diag(q, q, 1), a positive float.
        """
        chi = self._chi
        np.subtract(pose, tab.ref[j], out=self._chi_e)
        chi[2] = wrap_angle(float(chi[2]))
        np.subtract(u_prev, tab.ur_prev[j], out=self._chi_u)
        e_lin = np.dot(tab.F[j], chi, out=self._buf_e)  # predicted error w.r.t. the linearisation trajectory at dU = 0
        if target is None:  # ... and w.r.t. the time-indexed reference
            E, E_xy = e_lin, self._e_xy
        else:
            E, E_xy = np.subtract(e_lin, target, out=self._buf_E), self._E_xy

        if q != self._qdiag_q:
            self._qdiag.reshape(-1, 3)[:, :2] = q
            self._qdiag_q = q
        np.dot(tab.theta_t[j], np.multiply(E, self._qdiag, out=self._buf_qE), out=self._qvec_du)
        px = np.multiply(tab.p_q[j], q, out=self._buf_px)  # P = q P_q + P_c
        px += tab.p_c[j]

        np.copyto(self._buf_bounds, tab.bounds[j])
        self._shift_blocks[...] = self._chi_u
        self._bounds_in -= self._buf_shift  # Eq. 18 on u_hat_i = u_hat(k-1) + ..., both bounds at once
        # Slack rows |e_x,i|, |e_y,i| <= eps + c with the margin c that makes the QP feasible by construction.
        tmp = np.add(E, tab.hold[j], out=self._buf_tmp)
        np.abs(tmp, out=tmp)
        margin = max(0.0, float(self._tmp_xy.max()) - self._slack_max)
        np.subtract(margin, E_xy, out=self._hi_slack)
        np.subtract(-margin, E_xy, out=self._lo_slack)
        return QPValues(j, q, e_lin, self._chi_u, self._qvec, self._buf_lo, self._buf_hi, px, tab.ax[j])
