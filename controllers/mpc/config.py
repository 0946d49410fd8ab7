"""Parameters of the MPC (paper Sec. 3.1 and Eq. 31) and the OSQP settings they give.

Values from the paper are the defaults from :mod:`controllers.paper`; the ones
it leaves out (N_p = 15, N_c = 2, R = 0.1 I, rho = 100) were chosen by the
sweep in ``benchmarks/sweep_mpc.py``, measurements and reasons in
``controllers/MPC_TUNING.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers import paper
from controllers.types import ControllerConfigError

__all__ = [
    "MPCConfig",
    "REFERENCE_SELECTIONS",
    "MAX_PREDICTION_HORIZON",
    "MAX_CONTROL_HORIZON",
    "WEIGHT_RATIO_Q_RANGE",
    "MAX_COST_WEIGHT",
    "ADMM_RHO_RANGE",
]

#: Valid values of :attr:`MPCConfig.reference_selection`.
REFERENCE_SELECTIONS = ("time", "nearest")

#: Largest N_p. For every reference sample the MPC keeps the dense condensed
#: prediction matrices Theta (3 N_p x n N_c, twice) and F (3 N_p x (3 + n)) and
#: the slack rows of A (4 N_p x n N_c), so memory and step time grow with N_p
#: (a horizon of 1e5 steps needs tens of GB). 200 steps are 100 s of look-ahead
#: at T = 0.5 s, more than the paper's 30 s paths; the sweep's best is 15.
MAX_PREDICTION_HORIZON = 200

#: Largest N_c: the Hessian over the n N_c increments is dense, (n N_c)^2 per
#: reference sample, and OSQP factorises it every step; the sweep's best is 2.
MAX_CONTROL_HORIZON = 50

#: Valid weight ratios q of Q_i = diag(q, q, 1). Within it (and R, rho <=
#: MAX_COST_WEIGHT) OSQP solves or reports max-iter, measured at every corner;
#: far beyond it (q = 1e300) the KKT factorisation fails.
WEIGHT_RATIO_Q_RANGE = (1e-6, 1e6)

#: Largest r (R = r I) and rho, for the same reason as WEIGHT_RATIO_Q_RANGE.
MAX_COST_WEIGHT = 1e6

#: OSQP's own bounds of the ADMM step size (OSQP_RHO_MIN, OSQP_RHO_MAX).
ADMM_RHO_RANGE = (1e-6, 1e6)


@dataclass(frozen=True)
class MPCConfig:
    """Parameters of :class:`~controllers.mpc.MPCController` (paper Sec. 3.1 and Eq. 31).

    Attributes:
        control_period_s: Sampling period T [s] (paper: 0.5).
        prediction_horizon: N_p, predicted steps (paper: not given).
        control_horizon: N_c < N_p, steps with a free input increment.
        weight_ratio_q: Default q of Q_i = diag(q, q, 1) (Eq. 30) when
            :meth:`~controllers.mpc.MPCController.step` gets none [1/rad^2 per 1/m^2].
        input_rate_weight: r of R = r I on delta-u_hat [per (rad/s)^2].
        slack_weight_rho: rho on eps^2, eps the peak predicted position error
            beyond the margin [per m^2].
        u_max: Wheel-speed limit |u| <= u_max [rad/s] (Eq. 31: 7); pass the
            robot's actuator limit.
        du_max: Per-step rate limit |u(k) - u(k-1)| <= du_max [rad/s] (Eq. 31: 3).
        slack_max: eps_max, upper bound of the slack [m] (Eq. 31: 10).
        reference_selection: "time" (linearise at sample k) or "nearest"
            (at the sample nearest the measured position, paper Sec. 3.1.1).
        time_varying: Linearise along the whole horizon (True) or freeze the
            model at the selected sample as the paper does (False).
        eps_abs: OSQP absolute tolerance.
        eps_rel: OSQP relative tolerance.
        max_iter: OSQP iteration limit per solve.
        polish: OSQP solution polishing (off by default: OSQP 1.1 prints
            "Polishing not needed" lines even with verbose off).
        adaptive_rho: OSQP adaptive ADMM step size (interval fixed by
            ``adaptive_rho_interval``, never wall-time based, so runs repeat).
        adaptive_rho_interval: Iterations between ADMM step-size updates.
        admm_rho: OSQP's initial ADMM step size (not the slack weight).
    """

    control_period_s: float = paper.CONTROL_PERIOD_S
    prediction_horizon: int = 15
    control_horizon: int = 2
    weight_ratio_q: float = paper.FIXED_WEIGHT_RATIO_Q
    input_rate_weight: float = 0.1
    slack_weight_rho: float = 100.0
    u_max: float = paper.WHEEL_SPEED_LIMIT_RAD_S
    du_max: float = paper.WHEEL_SPEED_STEP_LIMIT_RAD_S
    slack_max: float = paper.SLACK_LIMIT
    reference_selection: str = "time"
    time_varying: bool = True
    eps_abs: float = 1e-4
    eps_rel: float = 1e-4
    max_iter: int = 4000
    polish: bool = False
    adaptive_rho: bool = True
    adaptive_rho_interval: int = 25
    admm_rho: float = 0.1

    def __post_init__(self) -> None:
        _positive(self, "control_period_s", " [s]")
        _integer(self, "control_horizon", 1, MAX_CONTROL_HORIZON)
        _integer(self, "prediction_horizon", 2, MAX_PREDICTION_HORIZON)
        if self.prediction_horizon <= self.control_horizon:
            raise ControllerConfigError(
                f"prediction_horizon (N_p={self.prediction_horizon}) must be greater than control_horizon "
                f"(N_c={self.control_horizon}), as in the paper's Eq. 16"
            )
        _in_range(self, "weight_ratio_q", *WEIGHT_RATIO_Q_RANGE)
        _in_range(self, "input_rate_weight", 0.0, MAX_COST_WEIGHT)
        _in_range(self, "slack_weight_rho", 0.0, MAX_COST_WEIGHT)
        _positive(self, "u_max", " [rad/s]")
        _positive(self, "du_max", " [rad/s per step]")
        _positive(self, "slack_max", " [m]")
        if self.reference_selection not in REFERENCE_SELECTIONS:
            raise ControllerConfigError(
                f"Unknown reference_selection {self.reference_selection!r}. Available: {', '.join(REFERENCE_SELECTIONS)}"
            )
        for name in ("time_varying", "polish", "adaptive_rho"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ControllerConfigError(f"{name} must be True or False, got {getattr(self, name)!r}")
        _positive(self, "eps_abs", "")
        _non_negative(self, "eps_rel", "")
        _integer(self, "max_iter", 1)
        _integer(self, "adaptive_rho_interval", 1)
        _in_range(self, "admm_rho", *ADMM_RHO_RANGE)

    def osqp_settings(self) -> dict:
        """The settings handed to ``osqp.OSQP.setup`` (OSQP 1.x names)."""
        return dict(
            eps_abs=float(self.eps_abs),
            eps_rel=float(self.eps_rel),
            max_iter=int(self.max_iter),
            polishing=bool(self.polish),
            adaptive_rho=bool(self.adaptive_rho),
            adaptive_rho_interval=int(self.adaptive_rho_interval),
            rho=float(self.admm_rho),
            warm_starting=True,
            verbose=False,
        )


def _is_number(value: object) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float))


def _positive(cfg: MPCConfig, name: str, unit: str) -> None:
    value = getattr(cfg, name)
    if not _is_number(value) or not (math.isfinite(value) and value > 0):
        raise ControllerConfigError(f"{name} must be a positive finite number{unit}, got {value!r}")


def _non_negative(cfg: MPCConfig, name: str, unit: str) -> None:
    value = getattr(cfg, name)
    if not _is_number(value) or not (math.isfinite(value) and value >= 0):
        raise ControllerConfigError(f"{name} must be a finite number >= 0{unit}, got {value!r}")


def _in_range(cfg: MPCConfig, name: str, low: float, high: float) -> None:
    value = getattr(cfg, name)
    if not _is_number(value) or not (math.isfinite(value) and low <= value <= high):
        raise ControllerConfigError(f"{name} must be a finite number in [{low:g}, {high:g}], got {value!r}")


def _integer(cfg: MPCConfig, name: str, lowest: int, highest: int | None = None) -> None:
    value = getattr(cfg, name)
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lowest:
        raise ControllerConfigError(f"{name} must be an integer >= {lowest}, got {value!r}")
    if highest is not None and value > highest:
        raise ControllerConfigError(
            f"{name} must be an integer in [{lowest}, {highest}] (memory of the dense condensed QP), got {value!r}"
        )
