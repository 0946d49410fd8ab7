"""Open-loop reference feed-forward: the baseline that shows what slip does without feedback.

Every step it commands the wheel speeds that carry the reference from sample
k to sample k+1 in one control period on the ideal model,
``u_k = pinv(M) R(phi_r,k) (zeta_r,k+1 - zeta_r,k) / T`` (heading difference
wrapped, :func:`controllers.se2.chord_twists`), the same chord input the MPC
linearises about. It never looks at the measured pose, so any error it shows
is the start offset plus what the physics (slip, dynamics, pushes) adds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from controllers import paper
from controllers.chassis import wheel_to_body_matrix
from controllers.se2 import chord_twists
from controllers.types import ControllerConfigError, ControllerError

__all__ = ["FeedForwardController", "FeedForwardStep"]


@dataclass(frozen=True)
class FeedForwardStep:
    """One feed-forward step (a :class:`~controllers.types.StepReport` with no solver and no prediction).

    Attributes:
        u: Wheel-speed command [rad/s], (n,), clipped to +-``u_max``.
        q: NaN: the feed-forward has no weight ratio.
        ok: Always True.
        status: ``"open_loop"``.
        iterations: 0 (no solver).
        solve_time_s: 0.0 (no solver) [s].
        predicted_poses: None (no prediction).
    """

    u: np.ndarray
    q: float = math.nan
    ok: bool = True
    status: str = "open_loop"
    iterations: int = 0
    solve_time_s: float = 0.0
    predicted_poses: np.ndarray | None = None


class FeedForwardController:
    """Chord feed-forward of the reference through the pseudo-inverse kinematics.

    Args:
        wheel_to_body: The 3 x n matrix M mapping the n wheel speeds [rad/s] to the body twist.
        control_period_s: Period T between reference rows [s].
        u_max: Wheel-speed limit the command is clipped to [rad/s]; pass the
            robot's actuator limit.
    """

    name = "feedforward"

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
        self._twists: np.ndarray | None = None

    @property
    def period(self) -> float:
        """The control period T [s] (the same as :attr:`control_period_s`)."""
        return self.control_period_s

    def reset(self, reference_poses: ArrayLike) -> None:
        """Start along a reference sampled at the control period, (K >= 2, 3) [m, m, rad]."""
        ref = np.asarray(reference_poses, dtype=float)
        if ref.ndim != 2 or ref.shape[1] != 3 or ref.shape[0] < 2 or not np.all(np.isfinite(ref)):
            raise ControllerConfigError(f"reference_poses must be a finite (n >= 2, 3) array, got shape {ref.shape}")
        self._ref = ref
        self._twists = chord_twists(ref, self.control_period_s)

    def step(self, k: int, pose: ArrayLike | None = None) -> FeedForwardStep:
        """The chord input from reference sample k to k+1, 0 <= k < K - 1; ``pose`` is ignored."""
        if self._twists is None:
            raise ControllerError("step() called before reset(reference_poses)")
        if not 0 <= k < self._twists.shape[0] - 1:
            raise ControllerError(f"step index k={k} outside the reference (valid 0..{self._twists.shape[0] - 2})")
        return FeedForwardStep(np.clip(self._pinv @ self._twists[k], -self.u_max, self.u_max))
