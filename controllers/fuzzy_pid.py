"""Fuzzy gain-scheduled PID (the paper's related work, refs. 4-5): :mod:`controllers.pid` with scaled gains.

Each step ``Kp = s_p Kp0`` and ``Ki = s_i Ki0`` (``Kd`` kept) come from a zero-order Sugeno rule base on the distance
error ``E = |e_xy| / error_scale_m`` and its rate ``R = |d_k - d_k-1| / (T rate_scale_m_s)``, each clipped to [0, 1]
with triangular small/medium/large sets at 0, 0.5, 1 (product firing, weighted singletons). ``s_p`` rises from 1 to
``kp_scale_max`` with the error; ``s_i`` is 1 near the path and falls to 0 at large error or a fast approach.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from controllers import paper
from controllers.baseline import check_gain
from controllers.pid import TUNABLE as PID_TUNABLE
from controllers.pid import PIDController
from controllers.types import ControllerConfigError

#: Search ranges ``keyword: (low, high, log)`` for a tuner; kp [1/s], ki [1/s^2], kd [-], scales in their units.
TUNABLE: dict[str, tuple[float, float, bool]] = {
    **PID_TUNABLE,
    "kp_xy": (0.05, 1.0, True),
    "kp_phi": (0.05, 1.0, True),
    "kp_scale_max": (1.0, 2.0, False),
    "error_scale_m": (0.01, 0.5, True),
    "rate_scale_m_s": (0.01, 1.0, True),
}

#: Fraction of the way from 1 to ``kp_scale_max`` per rule: rows E small/medium/large, columns R small/medium/large.
_KP_RULES = np.array([[0.0, 0.0, 0.25], [0.5, 0.5, 0.75], [1.0, 1.0, 1.0]])
#: Ki scale per rule, same layout.
_KI_RULES = np.array([[1.0, 0.5, 0.0], [0.5, 0.25, 0.0], [0.0, 0.0, 0.0]])


def _memberships(x: float) -> np.ndarray:
    """Degrees of small, medium, large of an input normalised to [0, 1] (clipped), summing to 1."""
    x = min(max(x, 0.0), 1.0)
    return np.array([max(0.0, 1.0 - 2.0 * x), 1.0 - abs(2.0 * x - 1.0), max(0.0, 2.0 * x - 1.0)])


class FuzzyPIDController(PIDController):
    """The PID with ``Kp`` and ``Ki`` scaled each step by a 3 x 3 fuzzy rule base on the distance error.

    Args:
        wheel_to_body, control_period_s, u_max: As :class:`~controllers.pid.PIDController`.
        kp_scale_max: Largest factor on the base ``Kp`` (at large error) [-], >= 1.
        error_scale_m: Distance error counted fully "large" [m], > 0.
        rate_scale_m_s: Rate of the distance error counted fully "large" [m/s], > 0.
        **pid_gains: The base gains and clamps of :class:`~controllers.pid.PIDController`.
    """

    name = "fuzzy-pid"

    def __init__(
        self,
        wheel_to_body: ArrayLike,
        control_period_s: float = paper.CONTROL_PERIOD_S,
        u_max: float = paper.WHEEL_SPEED_LIMIT_RAD_S,
        *,
        kp_scale_max: float = 1.6,
        error_scale_m: float = 0.2,
        rate_scale_m_s: float = 0.2,
        **pid_gains: float,
    ) -> None:
        pid_gains = {"kp_xy": 1.0, "kp_phi": 1.0, **pid_gains}
        super().__init__(wheel_to_body, control_period_s, u_max, **pid_gains)
        self.kp_scale_max = check_gain("kp_scale_max", kp_scale_max)
        if self.kp_scale_max < 1.0:
            raise ControllerConfigError(f"kp_scale_max must be a finite number >= 1, got {kp_scale_max!r}")
        for key, value in (("error_scale_m", error_scale_m), ("rate_scale_m_s", rate_scale_m_s)):
            if check_gain(key, value) == 0.0:
                raise ControllerConfigError(f"{key} must be a finite number > 0, got {value!r}")
        self.error_scale_m = float(error_scale_m)
        self.rate_scale_m_s = float(rate_scale_m_s)

    def schedule(self, distance_m: float, rate_m_s: float) -> tuple[float, float]:
        """The gain factors ``(s_p, s_i)`` for a distance error [m] and its rate [m/s] (sign ignored)."""
        weights = np.outer(
            _memberships(abs(distance_m) / self.error_scale_m), _memberships(abs(rate_m_s) / self.rate_scale_m_s)
        )
        s_p = 1.0 + (self.kp_scale_max - 1.0) * float(np.sum(weights * _KP_RULES))
        return s_p, float(np.sum(weights * _KI_RULES))

    def gains(self, error: np.ndarray, previous_error: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The PID's gains with ``Kp`` and ``Ki`` scaled by :meth:`schedule`; the rate is 0 at the first step."""
        distance = math.hypot(error[0], error[1])
        previous = distance if previous_error is None else math.hypot(previous_error[0], previous_error[1])
        s_p, s_i = self.schedule(distance, (distance - previous) / self.control_period_s)
        return s_p * self.kp, s_i * self.ki, self.kd
