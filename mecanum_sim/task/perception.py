"""What the robot knows: the env's sensors and pose estimator, fed the backend's samples period by period.

With ``feedback="truth"`` no sensor is simulated and the estimate is the true pose with zero covariance.
Otherwise a :class:`~mecanum_sim.sensing.SensorSuite` turns each period's
:class:`~mecanum_sim.physics.samples.RawStream` into readings and the estimator of that name turns them into a
:class:`~mecanum_sim.sensing.PoseEstimate`; the robot's own view of its motion (for the observation) is the
estimate's mean twist over the period and the encoder wheel speeds.
"""

from __future__ import annotations

import math

import numpy as np

from mecanum_sim.errors import ConfigError
from mecanum_sim.physics.backends.base import PlanarState
from mecanum_sim.physics.kinematics import twist_between, wrap_angle
from mecanum_sim.sensing import Measurements, PoseEstimate, RawStream, SensorSpec, SensorSuite, make_estimator

__all__ = ["Perception"]


class Perception:
    """The env's sensors and estimator.

    Args:
        feedback: One of :data:`mecanum_sim.sensing.FEEDBACK_MODES`.
        spec: Sensor parameters (validated by the caller).
        wheel_to_body: (3, W) wheel-to-body matrix the estimators use.
        physics_dt_s: Physics step [s].
        control_period_s: Control period [s].
    """

    def __init__(
        self, feedback: str, spec: SensorSpec, wheel_to_body: np.ndarray, physics_dt_s: float, control_period_s: float
    ) -> None:
        self.feedback, self.spec = feedback, spec
        self._m = np.asarray(wheel_to_body, dtype=float)
        self._dt, self._period = float(physics_dt_s), float(control_period_s)
        make_estimator(feedback, spec, self._m)  # refuse a bad name or matrix now, not at reset
        self.estimate: PoseEstimate | None = None
        self.measurements: Measurements | None = None

    @property
    def simulated(self) -> bool:
        """Whether sensors are simulated (every feedback but ``"truth"``)."""
        return self.feedback != "truth"

    def reset(self, rng: np.random.Generator, t0: float, state: PlanarState) -> PoseEstimate:
        """Start an episode at the true ``state`` at t0 [s]; the sensor noise streams are spawned from ``rng``."""
        self.measurements = None
        if self.simulated:
            self._suite = SensorSuite(self.spec, self._dt, self._m.shape[1], rng)
            counts0 = self._suite.reset(t0, state.wheel_angles, state.pose)
            self._estimator = make_estimator(self.feedback, self.spec, self._m)
            self._estimator.reset(state.pose, t0, counts0)
            self._encoder = (t0, counts0)
        self._wheel_speeds = np.zeros(self._m.shape[1])
        self.estimate = PoseEstimate(t0, np.array(state.pose, dtype=float), np.zeros((3, 3)))
        self._previous = self.estimate
        return self.estimate

    def update(self, t: float, state: PlanarState, samples: RawStream | None) -> PoseEstimate:
        """The estimate at the end of a period at t [s] from its ``samples`` (unused with truth feedback)."""
        self._previous = self.estimate
        if not self.simulated:
            self.estimate = PoseEstimate(t, np.array(state.pose, dtype=float), np.zeros((3, 3)))
            return self.estimate
        if samples is None:
            raise ConfigError(f"the backend gave no sensor samples, which feedback={self.feedback!r} needs")
        meas = self._suite.measure(samples)
        self.measurements = meas
        self.estimate = self._estimator.update(meas)
        if meas.encoder_t.size:
            t_last, counts = float(meas.encoder_t[-1]), meas.encoder_counts[-1]
            quantum = 2.0 * math.pi / self.spec.encoder_counts_per_rev
            self._wheel_speeds = (counts - self._encoder[1]) * quantum / (t_last - self._encoder[0])
            self._encoder = (t_last, counts)
        return self.estimate

    def drawn(self) -> dict:
        """What the seed drew for the sensors this episode (for ``info["scenario"]``): the initial gyro bias."""
        return {"gyro_bias_rad_s": self._suite.gyro_bias} if self.simulated else {}

    def observed_motion(self, state: PlanarState) -> tuple[np.ndarray, np.ndarray]:
        """(body twist, wheel speeds) the robot knows of the last period: the truth's with truth feedback."""
        if not self.simulated:
            return state.twist, state.wheel_speeds
        return twist_between(self._previous.pose, self.estimate.pose, self._period), self._wheel_speeds

    def error(self, true_pose: np.ndarray) -> np.ndarray:
        """Estimate minus truth (3,) [m, m, rad], heading wrapped."""
        e = self.estimate.pose - np.asarray(true_pose, dtype=float)
        e[2] = wrap_angle(float(e[2]))
        return e
