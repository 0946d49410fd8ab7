"""Body-frame PID on the pose error plus the reference's chord feed-forward (the paper's related work, ref. 2).

``nu_k = R(phi) (zeta_r,k+1 - zeta_r,k) / T + Kp e_k + I_k + Kd (e_k - e_k-1) / T`` with the body-frame error
``e_k = R(phi) (zeta_r,k - zeta_k)`` (heading wrapped); zero gains give the feed-forward and ``Kp = 1/T`` is deadbeat
on the ideal model. ``I_k = clip(I_k-1 + Ki e_k T, +-I_max)`` is held while the command saturates (anti-windup);
the derivative is zero at the first step. Gains are diagonal: one value for x and y, one for the heading.
:data:`TUNABLE` holds a tuner's ranges in physical units.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from controllers import paper
from controllers.baseline import ReferenceTracker, check_gain
from controllers.se2 import body_frame_error, chord_deltas
from controllers.types import BasicStep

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
    """PID per body axis on the pose error plus the chord feed-forward.

    Args:
        wheel_to_body: The 3 x n matrix M, body twist = M u.
        control_period_s: Control period T between reference rows [s].
        u_max: Wheel-speed limit [rad/s]; the command is scaled uniformly into +-u_max.
        kp_xy, ki_xy, kd_xy: Gains of the x and y errors [1/s, 1/s^2, -].
        kp_phi, ki_phi, kd_phi: Gains of the heading error [1/s, 1/s^2, -].
        i_max_xy, i_max_phi: Clamps of the integral terms [m/s, rad/s].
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
        """The ``(Kp, Ki, Kd)`` diagonals, each (3,), for e_k and e_k-1 (None at first); subclasses schedule them."""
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
