"""The physics-rate samples of one control period: what a backend hands the sensor models.

Sample i is the state after physics step k_i (counted from the episode start), k_i > 0, at t_i = k_i dt;
consecutive periods continue the same grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RawStream"]


@dataclass(frozen=True)
class RawStream:
    """The physics-rate samples of one control period, as a backend produces them.

    Attributes:
        t: (n,) sample times [s], strictly increasing, on the grid t0 + k dt with k > 0.
        wheel_angle: (n, W) wheel hinge angles [rad], continuous (not wrapped).
        gyro: (n, 3) body angular velocity [rad/s].
        accel: (n, 3) specific force in the body frame, gravity included [m/s^2].
        pose: (n, 3) true planar pose [x, y, phi] [m, m, rad], phi continuous.
    """

    t: np.ndarray
    wheel_angle: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    pose: np.ndarray

    def __post_init__(self) -> None:
        for name in ("t", "wheel_angle", "gyro", "accel", "pose"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        n = self.t.shape[0] if self.t.ndim == 1 else -1
        shapes = [a.shape for a in (self.t, self.wheel_angle, self.gyro, self.accel, self.pose)]
        if n < 1 or self.wheel_angle.ndim != 2 or shapes[1][0] != n or shapes[2:] != [(n, 3)] * 3:
            raise ValueError(f"RawStream shapes {shapes}; valid: (n,), (n, W), (n, 3), (n, 3), (n, 3) with n >= 1")
