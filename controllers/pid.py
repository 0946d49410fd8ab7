"""Body-frame PID on the pose error with chord feed-forward of the reference (the paper's related work, ref. 2).

At step k (time kT) the command held over [kT, (k+1)T] aims at the reference
sample k+1: ``nu_k = R(phi) (zeta_r,k+1 - zeta_r,k) / T + Kp e_k + I_k + Kd (e_k - e_k-1) / T``
with the error ``e_k = R(phi) (zeta_r,k - zeta_k)`` in the robot's body frame
(``R`` the paper's Eq. 2, heading wrapped). The first term is the chord twist
of :func:`controllers.se2.chord_twists` expressed in the robot's frame (the
same when the heading is on the reference), so zero gains reproduce the
feed-forward, and on the ideal model ``Kp = 1/T`` removes the whole error in
one period (deadbeat). The integral ``I_k = clip(I_k-1 + Ki
e_k T, +-I_max)`` accumulates the gain-weighted error (so a scheduled ``Ki``
switches bumplessly); against wind-up it is clamped to ``I_max`` and held
(``I_k = I_k-1``) while the command saturates. The derivative is zero at the
first step. ``Kp, Ki, Kd`` are diagonal, one value shared by x and y and
one for the heading. ``nu_k`` becomes wheel speeds through ``pinv(M)``,
scaled uniformly into +-u_max. :data:`TUNABLE` holds the tuner's ranges in
physical units ([1/s], [1/s^2], [-]), the same for any T: ``Kp <= 2 /s`` is
at most deadbeat at T = 0.5 s and a time constant >= 0.5 s at smaller T.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from controllers import paper
from controllers.baseline import ReferenceTracker, check_gain
from controllers.se2 import body_frame_error, chord_deltas
from controllers.types import BasicStep

__all__ = ["PIDController", "TUNABLE"]

#: Search ranges ``keyword: (low, high, log)`` for a tuner; kp [1/s], ki [1/s^2], kd [-].
TUNABLE: dict[str, tuple[float, float, bool]] = {
    "kp_xy": (0.05, 2.0, True),
    "ki_xy": (0.001, 0.5, True),
    "kd_xy": (0.0, 0.3, False),
    "kp_phi": (0.05, 2.0, True),
    "ki_phi": (0.001, 0.5, True),
    "kd_phi": (0.0, 0.3, False),
}


class PIDController(ReferenceTracker):
    """PID per body axis on the pose error plus the reference's chord feed-forward.

    Args:
        wheel_to_body: The 3 x n matrix M mapping the n wheel speeds [rad/s] to the body twist.
        control_period_s: Control period T between reference rows [s].
        u_max: Wheel-speed limit [rad/s]; the command is scaled uniformly into +-u_max.
        kp_xy: Proportional gain of the x and y errors [1/s].
        ki_xy: Integral gain of the x and y errors [1/s^2].
        kd_xy: Derivative gain of the x and y errors [-].
        kp_phi: Proportional gain of the heading error [1/s].
        ki_phi: Integral gain of the heading error [1/s^2].
        kd_phi: Derivative gain of the heading error [-].
        i_max_xy: Clamp of the x and y integral terms [m/s].
        i_max_phi: Clamp of the heading integral term [rad/s].

    Raises:
        ControllerConfigError: If a gain or clamp is not a finite number >= 0,
            or M, T or u_max is invalid.
    """

    name = "pid"

    def __init__(
        self,
        wheel_to_body: ArrayLike,
        control_period_s: float = paper.CONTROL_PERIOD_S,
        u_max: float = paper.WHEEL_SPEED_LIMIT_RAD_S,
        *,
        kp_xy: float = 1.2,
        ki_xy: float = 0.3,
        kd_xy: float = 0.0,
        kp_phi: float = 1.2,
        ki_phi: float = 0.3,
        kd_phi: float = 0.0,
        i_max_xy: float = 0.1,
        i_max_phi: float = 0.3,
    ) -> None:
        super().__init__(wheel_to_body, control_period_s, u_max)
        xy = (("kp_xy", kp_xy), ("ki_xy", ki_xy), ("kd_xy", kd_xy), ("i_max_xy", i_max_xy))
        phi = (("kp_phi", kp_phi), ("ki_phi", ki_phi), ("kd_phi", kd_phi), ("i_max_phi", i_max_phi))
        pairs = [(check_gain(*a), check_gain(*b)) for a, b in zip(xy, phi)]
        self.kp, self.ki, self.kd, self.i_max = (np.array([a, a, b]) for a, b in pairs)
        self._deltas: np.ndarray | None = None
        self._integral = np.zeros(3)
        self._e_prev: np.ndarray | None = None

    def reset(self, reference_poses: ArrayLike) -> None:
        """Start along a reference sampled at the control period, (K >= 2, 3) [m, m, rad]; clears the integrators."""
        super().reset(reference_poses)
        self._deltas = chord_deltas(self._ref)
        self._integral = np.zeros(3)
        self._e_prev = None

    def gains(self, error: np.ndarray, previous_error: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The ``(Kp, Ki, Kd)`` diagonals for this step, each (3,); constant here, scheduled by subclasses.

        Args:
            error: Body-frame error e_k [m, m, rad], (3,).
            previous_error: e_k-1, or None at the first step.
        """
        return self.kp, self.ki, self.kd

    def step(self, k: int, pose: ArrayLike) -> BasicStep:
        """The command for step k (time kT), 0 <= k < K - 1, from the measured pose [x, y, phi] [m, m, rad]."""
        ref, p = self._checked(k, pose)
        T = self.control_period_s
        e = body_frame_error(p, ref[k])
        kp, ki, kd = self.gains(e, self._e_prev)
        derivative = np.zeros(3) if self._e_prev is None else (e - self._e_prev) / T
        self._e_prev = e
        without_integral = body_frame_error(p, p + self._deltas[k]) / T + kp * e + kd * derivative
        integral = np.clip(self._integral + ki * e * T, -self.i_max, self.i_max)
        command = self._command(without_integral + integral)
        if command.status == "saturated":  # anti-windup: hold the integral while the command saturates
            return self._command(without_integral + self._integral)
        self._integral = integral
        return command
