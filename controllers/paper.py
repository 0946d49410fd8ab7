"""The constants the source paper (Pang et al. 2021) fixes: the period T and the limits of Eq. 31 (defaults only)."""

from __future__ import annotations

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
