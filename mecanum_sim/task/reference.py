"""The reference as the task sees it: sampled every control period, errors and the observation.

:class:`ReferenceWindow` samples a :class:`~mecanum_sim.task.paths.Path` once per
episode shape (every control period from t = 0, plus the preview), and turns a
measured pose into the paper's errors (Eq. 29: distance and wrapped heading,
with the cross-track side) and into the observation vector of the env.
"""

from __future__ import annotations

import numpy as np

from mecanum_sim.physics.kinematics import rotation, wrap_angle
from mecanum_sim.task.paths import Path

__all__ = ["ReferenceWindow", "TrackingErrors"]


class TrackingErrors(tuple):
    """(distance [m], heading [rad], side) with side +1 left of the direction of travel, -1 right."""

    __slots__ = ()

    def __new__(cls, distance: float, heading: float, side: float):
        return super().__new__(cls, (distance, heading, side))


class ReferenceWindow:
    """A path sampled every control period.

    Args:
        path: The reference.
        control_period_s: Sampling period T [s].
        n_steps: Control periods in an episode.
        preview_steps: Reference samples ahead in the observation.
    """

    def __init__(self, path: Path, control_period_s: float, n_steps: int, preview_steps: int) -> None:
        self.path = path
        self.control_period_s = control_period_s
        self.n_steps = n_steps
        self.preview_steps = preview_steps
        times = control_period_s * np.arange(n_steps + preview_steps + 1)
        self._poses = path.sample(times)
        # Direction of travel at the samples, for the cross-track sign of dl (once, not every step).
        self._directions = path.velocity(times)[:, :2]

    def samples(self, extra_steps: int = 0) -> np.ndarray:
        """The reference at t = k T for k = 0 .. n_steps + extra_steps, shape (n_steps + 1 + extra_steps, 3)."""
        if extra_steps <= self.preview_steps:
            return self._poses[: self.n_steps + 1 + extra_steps].copy()
        return self.path.sample(self.control_period_s * np.arange(self.n_steps + 1 + extra_steps))

    def pose(self, k: int) -> np.ndarray:
        """The reference pose at t = k T."""
        if k < len(self._poses):
            return self._poses[k]
        return self.path.sample(np.array([k * self.control_period_s]))[0]

    def errors(self, k: int, pose: np.ndarray) -> TrackingErrors:
        """The paper's errors of ``pose`` against the reference at step ``k``."""
        ref = self.pose(k)
        delta = ref[:2] - pose[:2]
        distance = float(np.hypot(*delta))
        heading = float(wrap_angle(ref[2] - pose[2]))
        vel = self._directions[min(k, len(self._directions) - 1)]
        side = float(np.sign(vel[0] * (-delta[1]) - vel[1] * (-delta[0]))) or 1.0
        return TrackingErrors(distance, heading, side)

    def observation(self, k: int, pose: np.ndarray, twist: np.ndarray, wheel_speeds: np.ndarray) -> np.ndarray:
        """The observation (see ``MecanumTrackEnv``): reference now and ahead relative to the robot, twist, wheels."""
        R = rotation(pose[2])
        ref = self.pose(k)
        parts = [
            (R @ np.array([ref[0] - pose[0], ref[1] - pose[1], 0.0]))[:2],
            [wrap_angle(ref[2] - pose[2])],
            twist,
            wheel_speeds,
        ]
        for i in range(1, self.preview_steps + 1):
            r = self.pose(k + i)
            parts.append((R @ np.array([r[0] - pose[0], r[1] - pose[1], 0.0]))[:2])
            parts.append([wrap_angle(r[2] - pose[2])])
        return np.concatenate(parts).astype(np.float32)
