"""The paper's MPC (Section 3.1, Eqs. 9-23) as a reusable path-tracking controller.

State ``zeta = [x, y, phi]`` of the chassis reference point in the world frame
[m, m, rad], input ``u`` = the n wheel speeds [rad/s]. The prediction model
is the paper's Eq. 8/9, ``zeta_dot = f(zeta, u) = R(phi)^T M u``, with ``M`` the
3 x n wheel-to-body matrix the caller hands in and ``R`` the paper's Eq. 2
(world -> body).

Equation by equation (``e = zeta - zeta_r`` is the paper's ``zeta_hat``):

* Eq. 10 (linearisation): ``A = df/dzeta`` has only its heading column,
  ``[-s vx - c vy, c vx - s vy, 0]`` with ``[vx, vy] = (M u_r)[:2]``;
  ``B = R(phi_r)^T M``. Heading errors are wrapped to [-pi, pi) so a robot at
  -pi tracking a reference at +pi turns the short way.
* Eq. 11 (discretisation): ``A~ = I + T A``, ``B~ = T B`` as in the paper.
* Reference input ``u_r``: Eq. 10 needs a reference input that makes the
  reference a trajectory of the model. This is the one of the *discrete*
  model, the input that carries reference sample k to k+1 in one period (the
  chord, :func:`controllers.se2.chord_twists`),
  ``u_r,k = pinv(M) R(phi_r,k) (zeta_r,k+1 - zeta_r,k) / T`` (heading
  difference wrapped). With it ``zeta_r,k+1 = zeta_r,k + T f(zeta_r,k, u_r,k)``
  holds exactly, so perfect tracking is a fixed point of the prediction; the
  instantaneous reference velocity would leave a steady lag at T = 0.5 s.
* Eqs. 12-16 (prediction): as in the paper, the augmented state is
  ``chi = [e(k); u_hat(k-1)]`` with ``u_hat = u - u_r``, and the decision
  variable is the increment of ``u_hat`` (Eq. 12's ``B_hat`` adds it to
  ``u_hat``), with ``u_hat(k-1) = u(k-1) - u_r,k-1``. The increments of the
  applied input are then ``delta-u_hat + (u_r,k+i - u_r,k+i-1)``, and Eqs.
  18/20 limit the *applied* input by shifting their bounds by these known
  reference terms (the paper's Eq. 18 leaves them out, which is exact only for
  a constant ``u_r``). Past ``N_c``, ``u_hat`` is held (Eq. 15), i.e. the input
  follows the reference input. Penalising ``delta-u_hat`` rather than
  ``delta-u`` means following the reference costs nothing, so zero error is a
  fixed point; holding ``u`` itself past ``N_c`` leaves a steady heading error
  of ~0.1 rad on the circle, the optimiser compromising between a held input
  and a turning reference.
* Linear time-varying prediction (``time_varying=True``, the default): the
  paper says "all A_{k+i} were the same and all B_{k+i} also", i.e. one
  linearisation at the selected reference point, frozen over the horizon; its
  model then predicts along the straight line ``zeta_r,k + i (zeta_r,k+1 -
  zeta_r,k)``. Here the model is linearised at every reference sample of the
  horizon, ``A~_{k+i}, B~_{k+i}, u_r,k+i`` from ``zeta_r,k+i``, so the
  prediction bends with the path and the reference inputs change along it as
  they will. ``time_varying=False`` gives the paper's frozen model for
  comparison (measured in ``controllers/MPC_TUNING.md``: its straight-line
  prediction lags the curved paths by 0.26-0.30 m at the default N_p = 15,
  against < 0.1 mm for the time-varying model). The tables that follow from
  the reference alone are built at :meth:`MPCController.reset`
  (:mod:`controllers.mpc.tables`).
* Eq. 17 (cost): ``sum_i e_i^T Q_i e_i + dU^T R dU + rho eps^2`` with
  ``Q_i = diag(q, q, 1)`` (Eq. 30) and ``R = r I`` on delta-u_hat. ``q`` can
  change every step: only matrix values change, never the solver.
* Eqs. 18-21 (constraints and slack): Eq. 20 gives ``eps`` a zero column in the
  constraint matrix, so in the paper it never relaxes anything and its optimum
  is always 0. Here the wheel-speed limits (Eq. 18) and the rate limits
  (Eq. 20) stay HARD: they are what the motors can do, and a relaxed plan
  would just be clipped. Both are always feasible together (holding the
  previous input, which is kept within limits, satisfies them), so the only
  constraint that can conflict with them is one on the tracking itself.
  ``eps`` relaxes that one: ``|e_x,i| <= eps + c`` and ``|e_y,i| <= eps + c``
  (errors relative to the time-indexed reference) for every predicted step,
  ``0 <= eps <= eps_max`` (Eq. 31: 10, here in metres). With ``rho eps^2`` in
  the cost this penalises the peak predicted position error, which is the
  paper's own metric ("maximum fluctuation difference"). The margin
  ``c = max(0, max|E_hold| - eps_max)`` (E_hold: the predicted error when the
  previous input is held) is zero unless the robot is more than ``eps_max``
  away; it makes the QP feasible by construction, which is the paper's stated
  reason for the slack ("avoid non-feasible solutions").
* Reference selection: ``"time"`` linearises at sample ``k``; ``"nearest"``
  (the paper's Sec. 3.1.1) at the sample nearest the measured position,
  searched within ``k +- N_p`` (a closed path revisits its points: the
  circle's start and end coincide, and a global search would jump there).
  Either way the cost tracks the time-indexed reference ``zeta_r,k+i``, which
  is what the paper's errors measure; with ``"nearest"`` the target is
  expressed in the coordinates of the linearisation trajectory.
* Eqs. 22-23: the first increment is applied, ``u(k) = u(k-1) + du(k)*``,
  projected onto the limits so solver tolerances never leak into the command.

The QP is condensed (Eq. 19: decision variables ``[dU; eps]`` only), set up
once in OSQP with a fixed sparsity pattern (:mod:`controllers.mpc.layout`),
updated by values in CSC order and warm-started every step from the stored
last solution, so :meth:`MPCController.snapshot` / ``restore`` can replay a
step. Per reference sample the Hessian is tabulated in two parts
(``P = q P_q + P_c``) together with the constraint matrix values and the
constant parts of the bounds, so a step is a few small matrix-vector products
written into buffers allocated at construction
(:mod:`controllers.mpc.step_qp`). Only the report's own arrays are allocated
per step.

Modules: :mod:`~controllers.mpc.config` (parameters), :mod:`~controllers.mpc.layout`
(QP pattern), :mod:`~controllers.mpc.tables` (per-reference tables),
:mod:`~controllers.mpc.step_qp` (per-step values), :mod:`~controllers.mpc.solver`
(OSQP), :mod:`~controllers.mpc.controller` (the controller and its report).
"""

from controllers.mpc.config import REFERENCE_SELECTIONS, MPCConfig
from controllers.mpc.controller import MPCController, MPCStep

__all__ = ["MPCConfig", "MPCController", "MPCStep", "REFERENCE_SELECTIONS"]
