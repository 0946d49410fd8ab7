"""The values of one step's QP (paper Eqs. 16-21) from the reference tables, the measured pose, u(k-1) and q."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from controllers.mpc.layout import QPLayout
from controllers.mpc.tables import ReferenceTables
from controllers.se2 import wrap_angle


class QPValues(NamedTuple):
    """One step's QP values (OSQP's q, l, u and the values of P and A in CSC order) and what reads its solution.

    Attributes:
        j: Reference sample the model is linearised at.
        q: Weight ratio of Q_i = diag(q, q, 1).
        e_lin: Predicted errors at dU = 0 w.r.t. the linearisation trajectory, (3 N_p,).
        uhat_prev: u_hat(k-1) = u(k-1) - u_r,j-1 [rad/s], (n,).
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


def assemble_qp(
    tab: ReferenceTables,
    layout: QPLayout,
    j: int,
    target: np.ndarray | None,
    pose: np.ndarray,
    u_prev: np.ndarray,
    q: float,
    slack_max: float,
) -> QPValues:
    """The QP at linearisation sample j from the measured pose [m, m, rad], u(k-1) [rad/s], q and eps_max [m].

    ``target`` is the time-indexed reference minus the linearisation trajectory, (3 N_p,), or None where it is zero.
    """
    chi_e = pose - tab.ref[j]
    chi_e[2] = wrap_angle(float(chi_e[2]))
    chi_u = u_prev - tab.ur_prev[j]
    e_lin = np.dot(tab.F[j], np.concatenate([chi_e, chi_u]))  # w.r.t. the linearisation trajectory at dU = 0
    E = e_lin if target is None else e_lin - target  # ... and w.r.t. the time-indexed reference
    n_p = E.size // 3
    QE = E.copy()  # Q_i E_i with Q_i = diag(q, q, 1)
    QE.reshape(n_p, 3)[:, :2] *= q
    qvec = np.zeros(layout.n)
    np.dot(tab.theta_t[j], QE, out=qvec[:-1])
    px = tab.p_q[j] * q  # P = q P_q + P_c
    px += tab.p_c[j]
    bounds = tab.bounds[j].copy()
    bounds[:, : layout.n_inputs] -= np.tile(chi_u, layout.n_inputs // chi_u.size)  # Eq. 18 on u_hat(k-1) + ...
    lo, hi = bounds
    # Slack rows |e_x,i|, |e_y,i| <= eps + c with the margin c that makes the QP feasible by construction.
    E_xy = E.reshape(n_p, 3)[:, :2]
    margin = max(0.0, float(np.abs(E + tab.hold[j]).reshape(n_p, 3)[:, :2].max()) - slack_max)
    hi[layout.r_slack : layout.r_eps : 2] = (margin - E_xy).ravel()
    lo[layout.r_slack + 1 : layout.r_eps : 2] = (-margin - E_xy).ravel()
    return QPValues(j, q, e_lin, chi_u, qvec, lo, hi, px, tab.ax[j])
