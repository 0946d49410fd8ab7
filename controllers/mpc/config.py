"""Parameters of the MPC (paper Sec. 3.1 and Eq. 31) and the OSQP settings they give.

Paper values come from :mod:`controllers.paper`; the ones it leaves out (N_p = 15, N_c = 2, R = 0.1 I, rho = 100)
were chosen by ``benchmarks/sweep_mpc.py`` (``docs/mpc.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers import paper
from controllers.types import ControllerConfigError

#: Valid values of :attr:`MPCConfig.reference_selection`.
REFERENCE_SELECTIONS = ("time", "nearest")
#: Largest N_p: the dense condensed tables grow with it per reference sample.
MAX_PREDICTION_HORIZON = 200
#: Largest N_c: the Hessian over the n N_c increments is dense.
MAX_CONTROL_HORIZON = 50
#: Valid weight ratios q of Q_i = diag(q, q, 1): OSQP's factorisation is sound within them.
WEIGHT_RATIO_Q_RANGE = (1e-6, 1e6)
#: Largest r (R = r I) and rho, for the same reason.
MAX_COST_WEIGHT = 1e6
#: OSQP's own bounds of the ADMM step size (OSQP_RHO_MIN, OSQP_RHO_MAX).
ADMM_RHO_RANGE = (1e-6, 1e6)


@dataclass(frozen=True)
class MPCConfig:
    """Parameters of :class:`~controllers.mpc.MPCController` (paper Sec. 3.1 and Eq. 31).

    Attributes:
        control_period_s: Sampling period T [s] (paper: 0.5).
        prediction_horizon: N_p, predicted steps.
        control_horizon: N_c < N_p, steps with a free input increment.
        weight_ratio_q: q of Q_i = diag(q, q, 1) (Eq. 30) when ``step`` gets none.
        input_rate_weight: r of R = r I on delta-u_hat [per (rad/s)^2].
        slack_weight_rho: rho on eps^2, eps the peak predicted position error beyond the margin [per m^2].
        u_max: Wheel-speed limit |u| <= u_max [rad/s] (Eq. 31: 7).
        du_max: Per-step rate limit |u(k) - u(k-1)| <= du_max [rad/s] (Eq. 31: 3).
        slack_max: eps_max, upper bound of the slack [m] (Eq. 31: 10).
        reference_selection: "time" (linearise at sample k) or "nearest" (at the sample nearest the measured
            position, paper Sec. 3.1.1).
        time_varying: Linearise along the whole horizon (True) or freeze the model at the selected sample (paper).
        eps_abs, eps_rel, max_iter, polish: OSQP tolerances, iteration limit and solution polishing.
        adaptive_rho, adaptive_rho_interval: OSQP's ADMM step-size adaptation, every N iterations (repeatable).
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
        self._number("control_period_s", "a positive finite number [s]", lambda v: v > 0)
        self._integer("control_horizon", 1, MAX_CONTROL_HORIZON)
        self._integer("prediction_horizon", 2, MAX_PREDICTION_HORIZON)
        if self.prediction_horizon <= self.control_horizon:
            raise ControllerConfigError(
                f"prediction_horizon (N_p={self.prediction_horizon}) must be greater than control_horizon "
                f"(N_c={self.control_horizon}), as in the paper's Eq. 16"
            )
        for name, (low, high) in (
            ("weight_ratio_q", WEIGHT_RATIO_Q_RANGE),
            ("input_rate_weight", (0.0, MAX_COST_WEIGHT)),
            ("slack_weight_rho", (0.0, MAX_COST_WEIGHT)),
            ("admm_rho", ADMM_RHO_RANGE),
        ):
            self._number(name, f"a finite number in [{low:g}, {high:g}]", lambda v, lo=low, hi=high: lo <= v <= hi)
        for name, unit in (("u_max", " [rad/s]"), ("du_max", " [rad/s per step]"), ("slack_max", " [m]")):
            self._number(name, f"a positive finite number{unit}", lambda v: v > 0)
        self._number("eps_abs", "a positive finite number", lambda v: v > 0)
        self._number("eps_rel", "a finite number >= 0", lambda v: v >= 0)
        if self.reference_selection not in REFERENCE_SELECTIONS:
            raise ControllerConfigError(
                f"Unknown reference_selection {self.reference_selection!r}. "
                f"Available: {', '.join(REFERENCE_SELECTIONS)}"
            )
        for name in ("time_varying", "polish", "adaptive_rho"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ControllerConfigError(f"{name} must be True or False, got {getattr(self, name)!r}")
        self._integer("max_iter", 1)
        self._integer("adaptive_rho_interval", 1)

    def _number(self, name: str, valid: str, ok) -> None:
        value = getattr(self, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and ok(value)):
            raise ControllerConfigError(f"{name} must be {valid}, got {value!r}")

    def _integer(self, name: str, lowest: int, highest: int | None = None) -> None:
        value = getattr(self, name)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lowest:
            raise ControllerConfigError(f"{name} must be an integer >= {lowest}, got {value!r}")
        if highest is not None and value > highest:
            raise ControllerConfigError(
                f"{name} must be an integer in [{lowest}, {highest}] (memory of the dense condensed QP), got {value!r}"
            )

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
