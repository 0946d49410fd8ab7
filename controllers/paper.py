"""The constants the source paper fixes (Pang et al. 2021), in one place.

Every default that comes from the paper refers to a name here, so a reader can
tell a paper value from a choice of this project: the sampling period T and the
limits of the optimisation problem, Eq. 31 (wheel speeds u in [-7, 7] rad/s,
per-step increments delta-u in [-3, 3] rad/s, relaxation factor eps in [0, 10]).
A controller for another robot takes its own limits as arguments; these are
only the defaults.
"""

from __future__ import annotations

__all__ = [
    "CONTROL_PERIOD_S",
    "WHEEL_SPEED_LIMIT_RAD_S",
    "WHEEL_SPEED_STEP_LIMIT_RAD_S",
    "SLACK_LIMIT",
    "FIXED_WEIGHT_RATIO_Q",
]

#: Sampling period T of the paper's simulations [s] (Sec. 4).
CONTROL_PERIOD_S = 0.5

#: Wheel-speed limit, |u| <= 7 [rad/s] (Eq. 31).
WHEEL_SPEED_LIMIT_RAD_S = 7.0

#: Limit of the wheel-speed change per control period, |delta-u| <= 3 [rad/s] (Eq. 31).
WHEEL_SPEED_STEP_LIMIT_RAD_S = 3.0

#: Upper bound of the relaxation factor, 0 <= eps <= 10 (Eq. 31); this package's eps is in [m].
SLACK_LIMIT = 10.0

#: Weight ratio q of the fixed MPC on Path I, Q_i = diag(q, q, 1) (Eq. 30, Sec. 4.1).
FIXED_WEIGHT_RATIO_Q = 25.0
