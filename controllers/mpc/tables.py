"""What the MPC's QP needs of the reference, tabulated once per reference for every linearisation sample j.

With ``chi = [e0; u_hat(k-1)]`` the predicted errors relative to the linearisation trajectory are
``e = F[j] chi + Theta[j] dU``, stacked ``[e_1; ...; e_Np]`` (paper Eqs. 12-16). ``F``, ``Theta``, the Hessian pieces,
the constraint values and the constant parts of the bounds depend on the reference only; a step combines them with
the measured pose, q and u(k-1).
"""

from __future__ import annotations

import numpy as np

from controllers.mpc.config import MPCConfig
from controllers.mpc.layout import QPLayout, upper_csc_order
from controllers.se2 import chord_deltas, chord_twists, wrap_angle

#: Most memory the tables of one reference may take [bytes].
MAX_TABLE_BYTES = 2**30


def table_bytes(n_samples: int, layout: QPLayout, prediction_horizon: int) -> int:
    """Upper estimate of the memory [bytes] :class:`ReferenceTables` keeps and builds for ``n_samples`` samples."""
    Np, nu, nw = prediction_horizon, layout.n_inputs, layout.n_wheels
    n_chi = 3 + nw
    kept = 3 + 12 * Np + nw + 2 * nu + 3 * Np * n_chi + 6 * Np * nu + 2 * layout.p_nnz + layout.a_nnz + 2 * layout.m
    transient = 3 * Np * (n_chi + nu) + 2 * nu * nu + 2 * layout.m
    return 8 * n_samples * (kept + transient)


class ReferenceTables:
    """Prediction model and QP values along reference poses ``ref`` (K, 3) for the chassis matrix M and pinv(M)."""

    def __init__(self, ref: np.ndarray, M: np.ndarray, M_pinv: np.ndarray, cfg: MPCConfig, layout: QPLayout) -> None:
        self.ref = ref
        self._tabulate_prediction(M, M_pinv, cfg)
        self._tabulate_qp(cfg, layout)

    def _tabulate_prediction(self, M: np.ndarray, M_pinv: np.ndarray, cfg: MPCConfig) -> None:
        """Eqs. 10-16 along the reference: linearisation trajectory, reference inputs, F and Theta."""
        ref = self.ref
        T = cfg.control_period_s
        Np, Nc = cfg.prediction_horizon, cfg.control_horizon
        K = ref.shape[0]
        nw = M.shape[1]
        d = chord_deltas(ref)
        ur = chord_twists(ref, T) @ M_pinv.T  # (K, n): u_r,l, the chord input
        # Eq. 10/11: heading column of A~ - I is T d(R^T v)/dphi = [-d_y, d_x]; B~ = T R^T M.
        a = np.stack([-d[:, 1], d[:, 0]], axis=1)
        c, s = np.cos(ref[:, 2]), np.sin(ref[:, 2])
        Rt = np.zeros((K, 3, 3))
        Rt[:, 0, 0], Rt[:, 0, 1], Rt[:, 1, 0], Rt[:, 1, 1], Rt[:, 2, 2] = c, -s, s, c, 1.0
        Bt = T * Rt @ M  # (K, 3, n)

        js = np.arange(K)
        steps = np.arange(Np + 1)
        if cfg.time_varying:
            sample = np.minimum(js[:, None] + steps[None, :], K - 1)  # (K, Np+1) sample of step i
            lin = ref[sample]  # linearisation trajectory L_{j,i}
            prev = np.maximum(js - 1, 0)
        else:
            sample = np.repeat(js[:, None], Np + 1, axis=1)
            lin = ref[:, None, :] + steps[None, :, None] * d[:, None, :]
            prev = js
        self.lin = lin[:, 1:]  # (K, Np, 3)
        self.ur_prev = ur[prev]  # (K, n): u_r,j-1 (frozen: u_r,j)
        ur_h = ur[sample[:, :Nc]]  # (K, Nc, n): u_r,j+i for i < N_c
        self.ur_in = ur_h.reshape(K, nw * Nc)
        self.dur = np.diff(np.concatenate([self.ur_prev[:, None, :], ur_h], axis=1), axis=1).reshape(K, nw * Nc)
        F = _sensitivities(a, Bt, sample, Np, Nc)
        n_chi = 3 + nw
        self.F = np.ascontiguousarray(F[:, :, :n_chi])
        self.theta = np.ascontiguousarray(F[:, :, n_chi:])  # (K, 3Np, nu)
        self.theta_t = np.ascontiguousarray(self.theta.transpose(0, 2, 1))
        # Predicted error when the applied input is held at u(k-1): dU = -dur.
        self.hold = np.einsum("jrc,jc->jr", self.theta, -self.dur)
        # Target of the errors in linearisation coordinates when selecting by time (0 when time-varying).
        self.target_time = self.target(js, js)
        self.has_target = bool(np.any(self.target_time != 0.0))

    def _tabulate_qp(self, cfg: MPCConfig, layout: QPLayout) -> None:
        """The QP values that do not depend on the step's pose, q or u(k-1) (Eqs. 18-20)."""
        K, nu = self.ref.shape[0], layout.n_inputs
        Np = cfg.prediction_horizon
        # Hessian pieces (Eq. 19: H = Theta^T Q Theta + R) in the CSC order of the upper triangle:
        # P = q p_q + p_c, with the slack's column appended.
        rows, cols = upper_csc_order(nu)
        txy = self.theta.reshape(K, Np, 3, nu)
        hxy = np.einsum("jpkr,jpkc->jrc", txy[:, :, :2], txy[:, :, :2])
        hphi = np.einsum("jpr,jpc->jrc", txy[:, :, 2], txy[:, :, 2])
        zeros = np.zeros((K, 1))
        self.p_q = np.ascontiguousarray(np.hstack([np.ascontiguousarray(hxy[:, rows, cols]), zeros]))
        self.p_c = np.ascontiguousarray(np.hstack([np.ascontiguousarray(hphi[:, rows, cols]), zeros]) + layout.p_base)
        ax = np.repeat(layout.a_base[None, :], K, axis=0)
        ax[:, layout.a_slack_pos] = self.theta.reshape(K, -1)[:, layout.a_slack_src]
        self.ax = ax
        lo = np.repeat(layout.lo[None, :], K, axis=0)
        hi = np.repeat(layout.hi[None, :], K, axis=0)
        # Eq. 18 on the applied input u_i = u_hat_i + u_r,i (u_hat(k-1) is subtracted per step) ...
        lo[:, :nu] = -cfg.u_max - self.ur_in
        hi[:, :nu] = cfg.u_max - self.ur_in
        # ... and Eq. 20 on its increments u_i - u_(i-1) = delta-u_hat_i + (u_r,i - u_r,i-1).
        lo[:, nu : 2 * nu] = -cfg.du_max - self.dur
        hi[:, nu : 2 * nu] = cfg.du_max - self.dur
        self.bounds = np.ascontiguousarray(np.stack([lo, hi], axis=1))  # (K, 2, m): [l; u] per sample

    def target(self, k, j) -> np.ndarray:
        """Time-indexed reference at k+1..k+N_p minus the linearisation trajectory of j, (.., 3 N_p)."""
        K = self.ref.shape[0]
        Np = self.lin.shape[1]
        idx = np.minimum(np.asarray(k)[..., None] + np.arange(1, Np + 1), K - 1)
        diff = self.ref[idx] - self.lin[j]
        diff[..., 2] = wrap_angle(diff[..., 2])
        return diff.reshape(*diff.shape[:-2], 3 * Np)


def _sensitivities(a: np.ndarray, Bt: np.ndarray, sample: np.ndarray, Np: int, Nc: int) -> np.ndarray:
    """d e_i / d[e0 (3) | u_hat(k-1) (n) | dU (n N_c)] for i = 1..N_p and every j, (K, 3 N_p, 3 + n + n N_c).

    Eq. 12's augmented model ``e_i+1 = A~ e_i + B~ u_hat_i`` for all j at once; u_hat is held past N_c (Eq. 15).
    """
    K, nw = Bt.shape[0], Bt.shape[2]
    n_chi = 3 + nw
    ncol = n_chi + nw * Nc
    S = np.zeros((K, 3, ncol))
    S[:, 0, 0] = S[:, 1, 1] = S[:, 2, 2] = 1.0
    F = np.empty((K, Np, 3, ncol))
    sel = np.zeros((nw, ncol))  # u_hat_i as a function of the columns
    sel[:, 3:n_chi] = np.eye(nw)
    for i in range(Np):
        if i < Nc:
            sel[:, n_chi + nw * i : n_chi + nw * (i + 1)] = np.eye(nw)
        l = sample[:, i]
        S_next = S.copy()
        S_next[:, :2, :] += a[l][:, :, None] * S[:, 2:3, :]
        S_next += Bt[l] @ sel
        S = S_next
        F[:, i] = S
    return F.reshape(K, 3 * Np, ncol)
