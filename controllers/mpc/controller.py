"""The MPC controller: reset along a reference, one QP solve per control period, snapshot and replay."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import osqp
from numpy.typing import ArrayLike

from controllers.chassis import wheel_to_body_matrix
from controllers.mpc.config import WEIGHT_RATIO_Q_RANGE, MPCConfig
from controllers.mpc.layout import QPLayout
from controllers.mpc.solver import STATUS_INTERRUPTED, STATUS_OK, OSQPOutput, admm_step_size, setup_solver
from controllers.mpc.step_qp import QPValues, assemble_qp
from controllers.mpc.tables import MAX_TABLE_BYTES, ReferenceTables, table_bytes
from controllers.types import ControllerConfigError, ControllerError

_Q_LOW, _Q_HIGH = WEIGHT_RATIO_Q_RANGE


@dataclass(frozen=True)
class MPCStep:
    """What one :meth:`MPCController.step` decided and why (a :class:`~controllers.types.StepReport`).

    Attributes:
        u: Applied wheel speeds u(k) [rad/s], (n,), always within the limits.
        du: Applied increment u(k) - u(k-1) [rad/s], (n,).
        q: Weight ratio q used in Q_i = diag(q, q, 1).
        ok: True if OSQP solved the QP and its solution was used.
        status: OSQP's status text, or why the step fell back to u(k-1).
        iterations: ADMM iterations of the solve.
        solve_time_s: OSQP's own update + solve time [s].
        step_time_s: Wall time of the whole step [s].
        predicted_poses: Poses at k+1..k+N_p under the plan (the held input if the solve failed), (N_p, 3).
        planned_inputs: Planned applied inputs u(k..k+N_c-1) [rad/s], (N_c, n).
        increments: The QP's optimal delta-u_hat(k..k+N_c-1) [rad/s], (N_c, n) (zeros if the solve failed).
        slack: Optimal eps [m] (NaN if the solve failed).
        reference_index: Reference sample the model was linearised at.
    """

    u: np.ndarray
    du: np.ndarray
    q: float
    ok: bool
    status: str
    iterations: int
    solve_time_s: float
    step_time_s: float
    predicted_poses: np.ndarray
    planned_inputs: np.ndarray
    increments: np.ndarray
    slack: float
    reference_index: int


@dataclass(frozen=True)
class MPCSnapshot:
    """The state :meth:`MPCController.snapshot` returns (opaque to callers)."""

    u_prev: np.ndarray
    x: np.ndarray
    y: np.ndarray
    admm_rho: float
    reference_id: int


class MPCController:
    """The paper's linearised MPC (Sec. 3.1) on OSQP: :meth:`reset` along a reference, then :meth:`step` per period.

    Args:
        wheel_to_body: The 3 x n matrix M, body twist = M u, of rank 3.
        config: Horizons, weights, limits and solver settings.
    """

    name = "mpc"

    def __init__(self, wheel_to_body: ArrayLike, config: MPCConfig = MPCConfig()) -> None:
        if not isinstance(config, MPCConfig):
            raise ControllerConfigError(f"config must be an MPCConfig, got {type(config).__name__}")
        M = wheel_to_body_matrix(wheel_to_body)
        self.config = config
        self._M = M
        self._M_pinv = np.linalg.pinv(M)
        self._nw = M.shape[1]
        self._np = config.prediction_horizon
        self._nc = config.control_horizon
        self._layout = QPLayout(self._nw, config)
        self._osqp_output = OSQPOutput()
        self._solver = setup_solver(self._layout, config.osqp_settings(), self._osqp_output)
        self._q_default = float(config.weight_ratio_q)
        self._select_time = config.reference_selection == "time"
        self._tables: ReferenceTables | None = None
        self._reference_id = 0
        self._x = np.zeros(self._layout.n)
        self._y = np.zeros(self._layout.m)
        self._admm_rho = config.admm_rho
        self._u_prev = np.zeros(self._nw)

    @property
    def control_period_s(self) -> float:
        """Control period T the controller was built for [s]."""
        return self.config.control_period_s

    @property
    def n_wheels(self) -> int:
        """Number of wheel-speed inputs n (columns of the wheel-to-body matrix)."""
        return self._nw

    @property
    def solver(self) -> osqp.OSQP:
        """The OSQP object, set up once in the constructor and only updated afterwards."""
        return self._solver

    def reset(self, reference_poses: ArrayLike, initial_input: ArrayLike | None = None) -> None:
        """Tabulate the prediction model along a reference and clear the solver state.

        Args:
            reference_poses: Row k is the reference pose [x, y, phi] at t = k T [m, m, rad], (K >= 2, 3); rows beyond
                the episode serve the horizon (past the last row the last sample is held).
            initial_input: u(-1) [rad/s], (n,), within +-u_max; default zeros.
        """
        ref = np.asarray(reference_poses, dtype=float)
        if ref.ndim != 2 or ref.shape[1] != 3 or ref.shape[0] < 2:
            raise ControllerConfigError(
                f"reference_poses must be a (K >= 2, 3) array of [x, y, phi], got shape {ref.shape}"
            )
        bad = np.flatnonzero(~np.all(np.isfinite(ref), axis=1))
        if bad.size:
            raise ControllerConfigError(f"reference_poses has non-finite values in row {bad[0]}")
        u0 = np.zeros(self._nw) if initial_input is None else np.asarray(initial_input, dtype=float)
        if u0.shape != (self._nw,) or not np.all(np.isfinite(u0)) or np.any(np.abs(u0) > self.config.u_max):
            raise ControllerConfigError(
                f"initial_input must be {self._nw} finite wheel speeds within +-{self.config.u_max} rad/s, "
                f"got {initial_input!r}"
            )
        needed = table_bytes(ref.shape[0], self._layout, self._np)
        if needed > MAX_TABLE_BYTES:
            raise ControllerConfigError(
                f"a reference of {ref.shape[0]} samples needs ~{needed / 2**20:.0f} MiB of MPC tables at "
                f"N_p={self._np}, N_c={self._nc}, {self._nw} wheels; at most {MAX_TABLE_BYTES / 2**20:.0f} MiB: "
                "shorten the reference or the horizons"
            )
        self._tables = ReferenceTables(ref.copy(), self._M, self._M_pinv, self.config, self._layout)
        self._reference_id += 1
        self._u_prev = u0.copy()
        self._x = np.zeros(self._layout.n)
        self._y = np.zeros(self._layout.m)
        if self.config.adaptive_rho:
            self._set_admm_rho(self.config.admm_rho)

    def snapshot(self) -> MPCSnapshot:
        """Opaque copy of the controller's state (previous input, warm start, ADMM step size)."""
        if self._tables is None:
            raise ControllerError("snapshot() called before reset(reference_poses)")
        return MPCSnapshot(self._u_prev.copy(), self._x.copy(), self._y.copy(), self._admm_rho, self._reference_id)

    def restore(self, state: MPCSnapshot) -> None:
        """Return to a state taken by :meth:`snapshot` after the same :meth:`reset`."""
        if not isinstance(state, MPCSnapshot):
            raise ControllerError(f"restore() needs a value returned by snapshot(), got {type(state).__name__}")
        if state.reference_id != self._reference_id:
            raise ControllerError("restore(): the snapshot was taken before the last reset()")
        self._u_prev = state.u_prev.copy()
        self._x = state.x.copy()
        self._y = state.y.copy()
        if state.admm_rho != self._admm_rho:
            self._set_admm_rho(state.admm_rho)

    @property
    def previous_input(self) -> np.ndarray:
        """u(k-1) [rad/s], the input the next step's rate limits refer to."""
        return self._u_prev.copy()

    def step(self, k: int, pose: ArrayLike, q: float | None = None) -> MPCStep:
        """One control period: solve the QP at step k from the measured pose, apply the first increment.

        Args:
            k: Step index, the reference row of the current time, 0 <= k < K.
            pose: Measured pose [x, y, phi] [m, m, rad], (3,).
            q: Weight ratio of Q_i = diag(q, q, 1); None -> config.weight_ratio_q.

        Returns:
            The applied input and the solve report; a failed solve holds u(k-1) with ``ok=False``.

        Raises:
            ControllerError: step before reset, k out of range, pose not 3 finite numbers, q outside
                WEIGHT_RATIO_Q_RANGE.
            KeyboardInterrupt: Ctrl-C arrived during the solve (OSQP catches SIGINT and returns).
        """
        t_start = time.perf_counter()
        qp = self._assemble(k, pose, q)
        solver = self._solver
        try:
            with self._osqp_output:
                # One call: OSQP recomputes its scaling (cost factor included, which depends on q)
                # from the new values; only rounding of the re-scaled vectors remembers the last step.
                solver.update(q=qp.qvec, l=qp.lo, u=qp.hi, Px=qp.px, Ax=qp.ax)
                solver.warm_start(x=self._x, y=self._y)
                res = solver.solve(raise_error=False)
        except Exception as exc:  # noqa: BLE001 - a solver error must not end a rollout
            why = _with_printed(f"OSQP raised {type(exc).__name__}: {exc}", self._osqp_output.take())
            return self._fallback(t_start, qp, why, 0, 0.0)
        printed = self._osqp_output.take()
        info = res.info
        if info.status_val == STATUS_INTERRUPTED:
            raise KeyboardInterrupt("OSQP solve interrupted")
        solve_time = float(info.solve_time + info.update_time)
        if self.config.adaptive_rho and info.rho_updates:
            self._admm_rho = admm_step_size(solver)
        x = res.x
        status_ok = info.status_val in STATUS_OK
        if not status_ok or not np.all(np.isfinite(x)):
            why = _with_printed(
                f"OSQP: {info.status}" if not status_ok else "OSQP returned a non-finite solution", printed
            )
            self._x = np.zeros(self._layout.n)
            self._y = np.zeros(self._layout.m)
            return self._fallback(t_start, qp, why, int(info.iter), solve_time)
        self._x = x  # fresh arrays every solve, never written to
        self._y = res.y
        return self._apply(t_start, qp, x, str(info.status), int(info.iter), solve_time)

    def qp_matrices(self, k: int, pose: ArrayLike, q: float | None = None) -> dict:
        """The QP :meth:`step` would solve now: OSQP data ``P`` (upper, CSC), ``q``, ``A``, ``l``, ``u``."""
        qp = self._assemble(k, pose, q)
        return {
            "P": self._layout.hessian(qp.px.copy()),
            "q": qp.qvec.copy(),
            "A": self._layout.constraints(qp.ax.copy()),
            "l": qp.lo.copy(),
            "u": qp.hi.copy(),
        }

    def _assemble(self, k, pose, q) -> QPValues:
        """Validate the step's inputs, select the linearisation sample and compute the QP values."""
        tab = self._tables
        if tab is None:
            raise ControllerError("step() called before reset(reference_poses)")
        K = tab.ref.shape[0]
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k < K:
            raise ControllerError(f"step index k={k!r} outside the reference (valid: integers 0..{K - 1})")
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ControllerError(f"pose must be 3 finite numbers [x, y, phi], got {pose!r}")
        if q is None:
            q = self._q_default
        elif (
            isinstance(q, bool)
            or not isinstance(q, (int, float, np.floating, np.integer))
            or not (math.isfinite(q) and _Q_LOW <= q <= _Q_HIGH)
        ):
            raise ControllerError(f"weight ratio q must be a finite number in [{_Q_LOW:g}, {_Q_HIGH:g}], got {q!r}")
        else:
            q = float(q)
        if self._select_time:
            j = int(k)
            target = tab.target_time[j] if tab.has_target else None
        else:
            # The paper's Sec. 3.1.1, searched within k +- N_p: a closed path revisits its points.
            lo, hi = max(0, k - self._np), min(K, k + self._np + 1)
            dist = np.sum((tab.ref[lo:hi, :2] - pose[:2]) ** 2, axis=1)
            j = lo + int(np.argmin(dist))
            target = tab.target(k, j)
        return assemble_qp(tab, self._layout, j, target, pose, self._u_prev, q, self.config.slack_max)

    def _apply(
        self, t_start: float, qp: QPValues, x: np.ndarray, status: str, iterations: int, solve_time: float
    ) -> MPCStep:
        """Apply the first increment of the QP's solution (Eqs. 22-23) and report the plan."""
        cfg, tab, nw = self.config, self._tables, self._nw
        j = qp.j
        dU = x[:-1]
        # Eqs. 22-23 on the applied input, projected onto the rate and wheel-speed limits.
        du_max, u_max = cfg.du_max, cfg.u_max
        du = dU[:nw] + tab.dur[j, :nw]
        np.minimum(np.maximum(du, -du_max, out=du), du_max, out=du)
        u = self._u_prev + du
        np.minimum(np.maximum(u, -u_max, out=u), u_max, out=u)
        du = u - self._u_prev
        self._u_prev = u
        # Predicted poses lin + (e_lin + Theta dU).
        pred = np.dot(tab.theta[j], dU)
        pred += qp.e_lin
        pred = pred.reshape(self._np, 3)
        pred += tab.lin[j]
        inc = dU.reshape(self._nc, nw)
        planned = np.cumsum(inc, axis=0)
        planned += qp.uhat_prev
        planned += tab.ur_in[j].reshape(self._nc, nw)
        return MPCStep(
            u=u.copy(),
            du=du,
            q=qp.q,
            ok=True,
            status=status,
            iterations=iterations,
            solve_time_s=solve_time,
            step_time_s=time.perf_counter() - t_start,
            predicted_poses=pred,
            planned_inputs=planned,
            increments=inc.copy(),
            slack=float(x[-1]),
            reference_index=j,
        )

    def _fallback(self, t_start: float, qp: QPValues, why: str, iterations: int, solve_time: float) -> MPCStep:
        """Hold u(k-1) (within limits by construction) and say why."""
        tab = self._tables
        e_hold = qp.e_lin + tab.hold[qp.j]
        return MPCStep(
            u=self._u_prev.copy(),
            du=np.zeros(self._nw),
            q=qp.q,
            ok=False,
            status=why,
            iterations=iterations,
            solve_time_s=solve_time,
            step_time_s=time.perf_counter() - t_start,
            predicted_poses=tab.lin[qp.j] + e_hold.reshape(self._np, 3),
            planned_inputs=np.repeat(self._u_prev[None, :], self._nc, axis=0),
            increments=np.zeros((self._nc, self._nw)),
            slack=float("nan"),
            reference_index=qp.j,
        )

    def _set_admm_rho(self, rho: float) -> None:
        with self._osqp_output:
            self._solver.update_settings(rho=rho)
        self._osqp_output.take()
        self._admm_rho = rho


def _with_printed(why: str, printed: str) -> str:
    """A fallback's reason plus what OSQP printed meanwhile, if anything."""
    return f"{why} (OSQP printed: {printed})" if printed else why
