"""What the baselines (feed-forward, PID, fuzzy PID, preview point) share: checks, the reference, the wheel command.

A body twist nu becomes wheel speeds ``u = s pinv(M) nu`` with ``s = min(1, u_max / max|pinv(M) nu|)``: the whole
vector is scaled, so a saturated command keeps its direction.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from controllers import paper
from controllers.chassis import wheel_to_body_matrix
from controllers.types import BasicStep, ControllerConfigError, ControllerError


def check_gain(name: str, value: float) -> float:
    """``value`` as a float if it is a finite number >= 0, else a ControllerConfigError naming ``name``."""
    try:
        gain = float(value)
    except (TypeError, ValueError):
        raise ControllerConfigError(f"{name} must be a finite number >= 0, got {value!r}") from None
    if not (math.isfinite(gain) and gain >= 0.0):
        raise ControllerConfigError(f"{name} must be a finite number >= 0, got {value!r}")
    return gain


class ReferenceTracker:
    """Base of the baselines: checks M (3 x n), the control period T [s] and the wheel-speed limit u_max [rad/s]."""

    name = "tracker"

    def __init__(
        self,
        wheel_to_body: ArrayLike,
        control_period_s: float = paper.CONTROL_PERIOD_S,
        u_max: float = paper.WHEEL_SPEED_LIMIT_RAD_S,
    ) -> None:
        M = wheel_to_body_matrix(wheel_to_body)
        if not (np.isfinite(control_period_s) and control_period_s > 0):
            raise ControllerConfigError(f"control_period_s must be a positive time [s], got {control_period_s!r}")
        if not (np.isfinite(u_max) and u_max > 0):
            raise ControllerConfigError(f"u_max must be a positive wheel speed [rad/s], got {u_max!r}")
        self._pinv = np.linalg.pinv(M)
        self.control_period_s = float(control_period_s)
        self.u_max = float(u_max)
        self._ref: np.ndarray | None = None

    def reset(self, reference_poses: ArrayLike) -> None:
        """Start along a reference sampled at the control period, (K >= 2, 3) [m, m, rad]."""
        ref = np.asarray(reference_poses, dtype=float)
        if ref.ndim != 2 or ref.shape[1] != 3 or ref.shape[0] < 2 or not np.all(np.isfinite(ref)):
            raise ControllerConfigError(f"reference_poses must be a finite (n >= 2, 3) array, got shape {ref.shape}")
        self._ref = ref

    def _check_index(self, k: int) -> np.ndarray:
        """The reference, after checking that ``k`` is in 0..K-2."""
        if self._ref is None:
            raise ControllerError("step() called before reset(reference_poses)")
        if not 0 <= k < self._ref.shape[0] - 1:
            raise ControllerError(f"step index k={k} outside the reference (valid 0..{self._ref.shape[0] - 2})")
        return self._ref

    def _checked(self, k: int, pose: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """The reference and the pose as a finite float (3,) array, after checking ``k``."""
        ref = self._check_index(k)
        p = np.asarray(pose, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ControllerError(f"pose must be a finite [x, y, phi] of shape (3,), got {pose!r}")
        return ref, p

    def _command(self, twist: np.ndarray) -> BasicStep:
        """Wheel speeds for a body twist [m/s, m/s, rad/s], scaled uniformly into +-u_max."""
        u = self._pinv @ twist
        peak = float(np.max(np.abs(u)))
        if peak > self.u_max:
            return BasicStep(u * (self.u_max / peak), status="saturated")
        return BasicStep(u, status="ok")
