"""Sensor models: the physics-rate samples of one control period in, readings on each sensor's own grid out.

Grid: physics step k = round((t - t0) / dt) counts from the ``reset`` time t0; a sensor of period P reads step k
when k > 0 and k mod round(P / dt) == 0, so its rate stays exact across control periods of any length. The noise
maths is in ``mecanum_sim.sensing.spec``. A fix measured at t_m waits in a queue until the first period whose end
t_end >= t_m + latency.

Randomness: the suite's generator spawns one child stream per noise source (gyro bias, gyro noise, accelerometer
noise, fix dropout, fix noise), each drawn in sample order, so one seed gives bit-identical readings however the
episode is cut into control periods.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mecanum_sim.physics.samples import RawStream
from mecanum_sim.sensing.spec import SensorSpec

__all__ = ["RawStream", "Fix", "Measurements", "SensorSuite"]


def _fields_equal(a, b) -> bool:
    """Field-wise equality of two dataclasses of one type, arrays compared element-wise."""
    if type(a) is not type(b):
        return NotImplemented
    return all(
        np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y
        for x, y in zip(vars(a).values(), vars(b).values())
    )


@dataclass(frozen=True, eq=False)
class Fix:
    """One absolute pose fix.

    Attributes:
        t_measured: Time the pose was measured [s].
        t_available: Time the fix reached the robot [s].
        pose: (3,) measured pose [x, y, phi] [m, m, rad].
    """

    t_measured: float
    t_available: float
    pose: np.ndarray

    __eq__ = _fields_equal
    __hash__ = None


@dataclass(frozen=True, eq=False)
class Measurements:
    """The sensor readings of one control period.

    Attributes:
        encoder_t: (ne,) encoder sample times [s].
        encoder_counts: (ne, W) int64 encoder counts.
        gyro_t: (ng,) IMU sample times [s].
        gyro_z: (ng,) gyro yaw rate [rad/s].
        accel: (ng, 3) accelerometer specific force, body frame [m/s^2].
        fixes: Fixes that became available in this period, oldest first.
        true_pose: (3,) true pose at ``t_end`` [m, m, rad]; only the truth estimator may read it.
        t_end: Time of the period's last physics sample [s].
    """

    encoder_t: np.ndarray
    encoder_counts: np.ndarray
    gyro_t: np.ndarray
    gyro_z: np.ndarray
    accel: np.ndarray
    fixes: tuple[Fix, ...]
    true_pose: np.ndarray
    t_end: float

    __eq__ = _fields_equal
    __hash__ = None


class SensorSuite:
    """Encoders, IMU and absolute fixes of one robot, fed the physics-rate samples period by period.

    Args:
        spec: Sensor parameters.
        physics_dt_s: Physics step [s]; every sensor period must be an integer multiple of it.
        n_wheels: Number of wheel encoders W.
        rng: The episode's generator; the suite spawns its noise streams from it.
    """

    def __init__(self, spec: SensorSpec, physics_dt_s: float, n_wheels: int, rng: np.random.Generator) -> None:
        spec.validate(physics_dt_s)
        self.spec, self.dt, self.n_wheels = spec, float(physics_dt_s), int(n_wheels)
        self._steps = spec.period_steps(self.dt)
        self._rng_bias, self._rng_gyro, self._rng_accel, self._rng_drop, self._rng_fix = rng.spawn(5)
        self._t0: float | None = None

    @property
    def gyro_bias(self) -> float:
        """The current true gyro z bias [rad/s] (for tests and recordings, not for estimators)."""
        return self._bias

    def counts(self, wheel_angle: np.ndarray) -> np.ndarray:
        """Encoder counts (int64) of wheel angles [rad]."""
        scale = self.spec.encoder_counts_per_rev / (2.0 * math.pi)
        return np.floor(np.asarray(wheel_angle, dtype=float) * scale).astype(np.int64)

    def reset(self, t0: float, wheel_angle0: np.ndarray, pose0: np.ndarray) -> np.ndarray:
        """Start an episode at time t0 [s]; returns the encoder counts (W,) at t0 for the estimator's reset.

        Args:
            t0: Episode start [s]: step 0 of every sensor grid.
            wheel_angle0: (W,) wheel angles at t0 [rad].
            pose0: (3,) true pose at t0 [m, m, rad].
        """
        wheel_angle0, pose0 = np.asarray(wheel_angle0, dtype=float), np.asarray(pose0, dtype=float)
        if wheel_angle0.shape != (self.n_wheels,) or pose0.shape != (3,):
            shapes = f"{wheel_angle0.shape}, {pose0.shape}"
            raise ValueError(f"reset needs wheel_angle0 ({self.n_wheels},) and pose0 (3,), got {shapes}")
        self._t0, self._k_last, self._queue = float(t0), 0, []
        self._bias = float(self._rng_bias.standard_normal() * self.spec.gyro_bias_sigma)
        return self.counts(wheel_angle0)

    def measure(self, raw: RawStream) -> Measurements:
        """The readings of one control period of physics samples (the periods must follow each other)."""
        if self._t0 is None:
            raise RuntimeError("SensorSuite.measure before reset")
        if raw.wheel_angle.shape[1] != self.n_wheels:
            raise ValueError(f"RawStream has {raw.wheel_angle.shape[1]} wheels, the suite {self.n_wheels}")
        k = np.rint((raw.t - self._t0) / self.dt).astype(np.int64)
        if k[0] <= self._k_last or np.any(np.diff(k) <= 0):
            raise ValueError(f"RawStream times must be increasing physics steps after step {self._k_last}")
        self._k_last = int(k[-1])
        enc, imu, fix = (k % s == 0 for s in self._steps)
        gyro_z, accel = self._imu(raw.gyro[imu, 2], raw.accel[imu])
        self._queue_fixes(raw.t[fix], raw.pose[fix])
        t_end = float(raw.t[-1])
        n_out = next((i for i, f in enumerate(self._queue) if f.t_available > t_end + 1e-9), len(self._queue))
        released, self._queue = tuple(self._queue[:n_out]), self._queue[n_out:]
        return Measurements(
            encoder_t=raw.t[enc],
            encoder_counts=self.counts(raw.wheel_angle[enc]),
            gyro_t=raw.t[imu],
            gyro_z=gyro_z,
            accel=accel,
            fixes=released,
            true_pose=raw.pose[-1].copy(),
            t_end=t_end,
        )

    def _imu(self, omega_z: np.ndarray, accel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gyro z with bias walk and white noise, accelerometer with white noise."""
        s, period = self.spec, self._steps[1] * self.dt
        steps = self._rng_bias.standard_normal(omega_z.size) * (s.gyro_bias_random_walk * math.sqrt(period))
        bias = np.cumsum(np.concatenate(([self._bias], steps)))[1:]  # sequential sums: the same for any cut
        if bias.size:
            self._bias = float(bias[-1])
        white = self._rng_gyro.standard_normal(omega_z.size) * (s.gyro_noise_density / math.sqrt(period))
        accel_noise = self._rng_accel.standard_normal(accel.shape) * (s.accel_noise_density / math.sqrt(period))
        return omega_z + bias + white, accel + accel_noise

    def _queue_fixes(self, t: np.ndarray, pose: np.ndarray) -> None:
        """Noisy fixes of the true poses at times t; each survives dropout and waits for its latency."""
        s = self.spec
        keep = self._rng_drop.random(t.size) >= s.fix_dropout
        sigma = np.array([s.fix_sigma_xy_m, s.fix_sigma_xy_m, s.fix_sigma_phi_rad])
        noise = self._rng_fix.standard_normal((t.size, 3)) * sigma
        for tm, z in zip(t[keep], (pose + noise)[keep]):
            self._queue.append(Fix(float(tm), float(tm) + s.fix_latency_s, z))
