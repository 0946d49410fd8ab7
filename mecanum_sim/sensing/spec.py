"""Sensor parameters: one frozen ``SensorSpec`` with realistic defaults, a JSON round trip and validation.

Sampling: a sensor of rate f [Hz] reads physics step k (counted from the episode start t0) when k > 0 and
k mod round(1 / (f dt)) == 0, so its period 1 / f must be an integer multiple of the physics step dt.

One sample of period P = 1 / f [s]:

* encoder: floor(theta cpr / (2 pi)) counts of the wheel angle theta [rad];
* gyro z: omega + b_k + (N_g / sqrt(P)) n_k, with b_k = b_(k-1) + B sqrt(P) n'_k and b_0 ~ N(0, sigma_b^2);
* accelerometer: specific force + (N_a / sqrt(P)) n_k on each axis (no bias);
* absolute fix: true pose + N(0, diag(sigma_xy^2, sigma_xy^2, sigma_phi^2)), lost with probability
  ``fix_dropout``, available ``fix_latency_s`` after it was measured.

n, n' are independent standard normals. The ``slip_*`` fields tune the estimators, not the sensors: the
wheel-implied twist differs from the true one by white noise of std sigma_v = slip_fraction * speed +
slip_floor_mps and power spectral density 2 slip_correlation_s sigma_v^2 (a process of that std and
correlation time, seen over times longer than it).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from typing import Any

from mecanum_sim.errors import ConfigError

__all__ = ["SensorSpec"]

_NONNEGATIVE = (
    "gyro_noise_density",
    "gyro_bias_sigma",
    "gyro_bias_random_walk",
    "accel_noise_density",
    "fix_sigma_xy_m",
    "fix_sigma_phi_rad",
    "slip_fraction",
    "slip_floor_mps",
    "slip_correlation_s",
)
_RATES = ("encoder_rate_hz", "gyro_rate_hz", "fix_rate_hz")
_IDEAL_COUNTS = 2**40  # quantum 2 pi / 2^40 ~ 6e-12 rad: below the float error of an integrated pose


@dataclass(frozen=True)
class SensorSpec:
    """Every sensor parameter, and the slip model the estimators assume.

    Attributes:
        encoder_counts_per_rev: Encoder counts per wheel revolution, an integer >= 1 (readings are always
            integer counts; ``ideal()`` uses 2^40).
        encoder_rate_hz: Encoder sample rate [Hz].
        gyro_rate_hz: IMU (gyro and accelerometer) sample rate [Hz].
        gyro_noise_density: Gyro white noise density [rad/s/sqrt(Hz)].
        gyro_bias_sigma: Std of the initial gyro z bias [rad/s].
        gyro_bias_random_walk: Gyro bias random walk [rad/s/sqrt(s)].
        accel_noise_density: Accelerometer white noise density [m/s^2/sqrt(Hz)].
        fix_rate_hz: Absolute pose fix rate [Hz].
        fix_sigma_xy_m: Fix position std per axis [m].
        fix_sigma_phi_rad: Fix heading std [rad].
        fix_latency_s: Time from a fix's measurement to its availability [s].
        fix_dropout: Probability that a fix is lost, in [0, 1).
        slip_fraction: Slip std as a fraction of speed [-].
        slip_floor_mps: Slip std at standstill [m/s].
        slip_correlation_s: Correlation time of the slip [s].
    """

    encoder_counts_per_rev: int = 4096  # 1024-line industrial incremental encoder, x4 quadrature decoding
    encoder_rate_hz: float = 125.0  # 100-200 Hz is usual; 8 ms is a multiple of both shipped timesteps (2, 4 ms)
    gyro_rate_hz: float = 250.0  # IMU output data rate; 4 ms, a multiple of both shipped timesteps
    gyro_noise_density: float = math.radians(0.014)  # Bosch BMI088 gyro: 0.014 deg/s/sqrt(Hz)
    gyro_bias_sigma: float = math.radians(0.1)  # residual bias after a standstill calibration (raw: up to 1 deg/s)
    gyro_bias_random_walk: float = math.radians(3.0 / 3600.0) / 10.0  # ~3 deg/h bias instability reached in ~100 s
    accel_noise_density: float = 150e-6 * 9.80665  # MEMS accelerometers: 100-200 ug/sqrt(Hz)
    fix_rate_hz: float = 10.0  # lidar localisation (scan matching) or UWB: ~10 Hz
    fix_sigma_xy_m: float = 0.015  # lidar localisation / UWB: 1-2 cm
    fix_sigma_phi_rad: float = math.radians(0.75)  # lidar localisation: 0.5-1 deg
    fix_latency_s: float = 0.075  # scan matching / ranging pipeline: 50-100 ms
    fix_dropout: float = 0.03  # a few % of fixes lost (failed matches, non-line-of-sight)
    slip_fraction: float = 0.03  # wheel-implied minus true speed: 2.5-3 % on the circle, 9-10 % on Path II
    slip_floor_mps: float = 0.005  # about a third of the slip at 0.5 m/s: slow motion is not trusted blindly
    slip_correlation_s: float = 0.1  # about a third of the 2.9 Hz roller hand-over period

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ConfigError(f"SensorSpec.{f.name} = {value!r} is invalid; valid: a real number")
            integral = f.name == "encoder_counts_per_rev" and math.isfinite(value) and float(value).is_integer()
            object.__setattr__(self, f.name, int(value) if integral else float(value))

    @classmethod
    def ideal(cls) -> SensorSpec:
        """No noise, no bias, no latency, no dropout, and a quantum far below float error; rates unchanged."""
        return cls(
            encoder_counts_per_rev=_IDEAL_COUNTS,
            gyro_noise_density=0.0,
            gyro_bias_sigma=0.0,
            gyro_bias_random_walk=0.0,
            accel_noise_density=0.0,
            fix_sigma_xy_m=0.0,
            fix_sigma_phi_rad=0.0,
            fix_latency_s=0.0,
            fix_dropout=0.0,
        )

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SensorSpec:
        """A spec from ``to_dict()`` output; missing keys take the defaults, unknown keys raise ConfigError."""
        valid = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(d) - set(valid))
        if unknown:
            raise ConfigError(f"unknown SensorSpec keys {', '.join(unknown)}; valid: {', '.join(valid)}")
        return cls(**d)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a JSON-able dict of Python ints and floats."""
        return dataclasses.asdict(self)

    def period_steps(self, physics_dt_s: float) -> tuple[int, int, int]:
        """Physics steps per sample of the encoders, the IMU and the fixes (call ``validate`` first)."""
        return tuple(int(round(1.0 / getattr(self, name) / physics_dt_s)) for name in _RATES)

    def validate(self, physics_dt_s: float | None = None, episode_s: float | None = None) -> None:
        """Raise a one-line ConfigError naming the first invalid field, its value and the valid range.

        Args:
            physics_dt_s: Physics step [s]; when given, every sample period must be an integer multiple of it.
            episode_s: Episode length [s]; when given, the fix latency must be shorter.
        """
        for name in _NONNEGATIVE:
            _require(
                name,
                getattr(self, name),
                math.isfinite(getattr(self, name)) and getattr(self, name) >= 0.0,
                "finite and >= 0",
            )
        for name in _RATES:
            _require(
                name,
                getattr(self, name),
                math.isfinite(getattr(self, name)) and getattr(self, name) > 0.0,
                "finite and > 0 [Hz]",
            )
        cpr, dropout, latency = self.encoder_counts_per_rev, self.fix_dropout, self.fix_latency_s
        _require("encoder_counts_per_rev", cpr, isinstance(cpr, int) and cpr >= 1, "an integer >= 1")
        _require("fix_dropout", dropout, 0.0 <= dropout < 1.0, "in [0, 1)")
        longest = math.inf if episode_s is None else float(episode_s)
        upper = "inf" if episode_s is None else f"the episode length {longest} s"
        _require("fix_latency_s", latency, 0.0 <= latency < longest, f"in [0, {upper})")
        if physics_dt_s is None:
            return
        dt = float(physics_dt_s)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ConfigError(f"physics_dt_s = {physics_dt_s!r} is invalid; valid: finite and > 0 [s]")
        for name in _RATES:
            ratio = 1.0 / getattr(self, name) / dt
            _require(
                name,
                getattr(self, name),
                round(ratio) >= 1 and abs(ratio - round(ratio)) <= 1e-9 * ratio,
                f"a rate whose period is an integer multiple of the physics step {dt} s, e.g. {0.2 / dt:g} Hz",
            )


def _require(name: str, value: Any, ok: bool, valid: str) -> None:
    """Raise a one-line ``ConfigError`` unless ``ok``."""
    if not ok:
        raise ConfigError(f"SensorSpec.{name} = {value!r} is invalid; valid: {valid}")
