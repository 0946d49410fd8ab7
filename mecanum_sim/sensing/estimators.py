"""Pose estimators: truth, encoder odometry, odometry with a gyro heading, and an EKF with delayed fixes.

Inputs of one encoder interval (t_a, t_b], dt = t_b - t_a: the body displacement d = M (theta_b - theta_a) with
theta = counts 2 pi / cpr and M the 3 x W wheel-to-body matrix, and the gyro increment g, the integral over the
interval of the gyro z samples joined linearly.

State x = [px, py, phi, b] (b: gyro z bias [rad/s]). Prediction, exact for a twist constant over the interval,
with the heading change dphi = d_phi (encoder heading) or g - b dt (gyro heading):
    p' = p + c Rot(phi + dphi / 2) d_xy,  c = sinc(dphi / 2),   phi' = phi + dphi,   b' = b;
    P' = F P F^T + Q,  F = df/dx,
    encoder heading: Q_[x,y,phi] = G S G^T,  G = blkdiag(c Rot, 1);
    gyro heading:    Q_[x,y] = c Rot S_xy (c Rot)^T,  Q_phiphi = N_g^2 dt,  Q_bb = B^2 dt;
    S = 2 tau sigma_v^2 dt M M^T / m,  sigma_v = slip_fraction speed + slip_floor_mps,  m = mean of (M M^T)_xx,
    (M M^T)_yy,  speed = (|d_xy| + l |d_phi|) / dt,  l = sqrt(m / (M M^T)_phiphi):
slip as equal, independent rim-speed errors of the wheels, scaled to sigma_v per translational axis.

EKF update with a fix z (pose), H = [I_3 0], R = diag(sigma_xy^2, sigma_xy^2, sigma_phi^2) + 1e-12 I:
    nu = z - H x (heading wrapped),  K = P H^T (H P H^T + R)^-1,  x += K nu,
    P = (I - K H) P (I - K H)^T + K R K^T.
Delayed fixes: the EKF keeps every interval's inputs and resulting (x, P) for the last fix_latency_s plus two
encoder periods. A fix measured at t_m in (t_a, t_b] restarts from the state at t_a, splits that interval at t_m
(inputs scaled by the time fraction), updates, and replays the kept inputs and fixes to now: the filter that had
the fix on time. A fix measured after the last encoder sample waits for the interval that covers it. The estimate
at the period end t_end continues the last interval's velocity and the gyro from the last encoder sample to t_end.

Numpy rather than filterpy: the delayed-fix replay needs the state history, and the filter itself is a few lines.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from mecanum_sim.errors import ConfigError
from mecanum_sim.sensing.sensors import Measurements
from mecanum_sim.sensing.spec import SensorSpec

__all__ = [
    "PoseEstimate",
    "Estimator",
    "TruthEstimator",
    "OdometryEstimator",
    "OdometryGyroEstimator",
    "EKFEstimator",
    "FEEDBACK_MODES",
    "make_estimator",
]

FEEDBACK_MODES = ("truth", "odometry", "odometry_gyro", "ekf")


@dataclass(frozen=True)
class PoseEstimate:
    """A pose estimate.

    Attributes:
        t: Time of the estimate [s].
        pose: (3,) [x, y, phi] [m, m, rad], phi continuous.
        cov: (3, 3) covariance of the pose [m^2, rad^2].
    """

    t: float
    pose: np.ndarray
    cov: np.ndarray


class Estimator(Protocol):
    """What the env and the backends call, once per control period."""

    def reset(self, pose0: np.ndarray, t0: float, wheel_counts0: np.ndarray) -> None: ...

    def update(self, meas: Measurements) -> PoseEstimate: ...


class TruthEstimator:
    """The true pose at the period end, with zero covariance."""

    def __init__(self, spec: SensorSpec, wheel_to_body: np.ndarray) -> None:
        spec.validate()

    def reset(self, pose0: np.ndarray, t0: float, wheel_counts0: np.ndarray) -> None:
        """Nothing to remember."""

    def update(self, meas: Measurements) -> PoseEstimate:
        """``meas.true_pose`` at ``meas.t_end``."""
        return PoseEstimate(meas.t_end, np.array(meas.true_pose, dtype=float), np.zeros((3, 3)))


@dataclass(slots=True)
class _Interval:
    """One encoder interval: inputs, and the state after it (and after the fixes inside it)."""

    t_a: float
    t_b: float
    d: tuple[float, float, float]
    g: float
    x: tuple | None = None
    P: tuple | None = None


class _Filter:
    """Dead reckoning with optional fix updates (module docstring); the class attributes pick the estimator.

    Internally x is a tuple of 4 floats and P a 4 x 4 tuple of tuples (the prediction runs at the encoder rate
    in plain Python arithmetic, cheaper than numpy on 4 x 4 matrices); numpy at the fixes and at the output.

    Attributes:
        gyro_heading: Heading from the gyro (and a bias state), else from the encoders.
        use_fixes: Correct with absolute fixes.
    """

    gyro_heading, use_fixes = True, True

    def __init__(self, spec: SensorSpec, wheel_to_body: np.ndarray) -> None:
        spec.validate()
        m = np.asarray(wheel_to_body, dtype=float)
        if m.ndim != 2 or m.shape[0] != 3 or m.shape[1] < 1:
            raise ConfigError(f"wheel_to_body has shape {m.shape}; valid: (3, W) with W >= 1")
        mmt = m @ m.T
        scale = 0.5 * (mmt[0, 0] + mmt[1, 1])
        if not (scale > 0.0 and mmt[2, 2] > 0.0):
            raise ConfigError("wheel_to_body must map the wheels to all of vx, vy and omega")
        self.spec, self._m = spec, m
        self._shape, self._lever = mmt / scale, math.sqrt(scale / mmt[2, 2])
        upper = self._shape.tolist()
        self._shape_upper = (tuple(upper[0]), (upper[1][1], upper[1][2], upper[2][2]))
        self._noise = (
            2.0 * spec.slip_correlation_s,
            spec.slip_fraction,
            spec.slip_floor_mps,
            spec.gyro_noise_density**2,
            spec.gyro_bias_random_walk**2,
        )
        self._quantum = 2.0 * math.pi / spec.encoder_counts_per_rev
        self._r = np.diag(np.square([spec.fix_sigma_xy_m, spec.fix_sigma_xy_m, spec.fix_sigma_phi_rad]) + 1e-12)
        self._horizon = spec.fix_latency_s + 2.0 / spec.encoder_rate_hz + 1e-6 if self.use_fixes else -math.inf
        self._base: tuple[float, tuple, tuple] | None = None

    def reset(self, pose0: np.ndarray, t0: float, wheel_counts0: np.ndarray) -> None:
        """Start at the known pose0 [m, m, rad] at t0 [s] with the encoder counts (W,) read at t0."""
        var_b = self.spec.gyro_bias_sigma**2 if self.gyro_heading else 0.0
        x0 = (*np.asarray(pose0, dtype=float).tolist(), 0.0)
        self._base = (float(t0), x0, tuple(map(tuple, np.diag([0.0, 0.0, 0.0, var_b]).tolist())))
        self._steps: list[_Interval] = []
        self._fixes: list[tuple[float, np.ndarray]] = []
        self._done, self._last = 0, None
        self._enc = (float(t0), np.asarray(wheel_counts0, dtype=np.int64).reshape(self._m.shape[1]))
        self._gyro_t, self._gyro_z = np.empty(0), np.empty(0)
        self._state = self._base

    @property
    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The full state [x, y, phi, b] (4,) and its covariance (4, 4) at the last update's t_end."""
        return np.array(self._state[1]), np.array(self._state[2])

    def update(self, meas: Measurements) -> PoseEstimate:
        """Take one period's readings; returns the estimate at ``meas.t_end``."""
        if self._base is None:
            raise RuntimeError("estimator update before reset")
        self._gyro_t = np.concatenate((self._gyro_t, meas.gyro_t))
        self._gyro_z = np.concatenate((self._gyro_z, meas.gyro_z))
        self._add_intervals(np.asarray(meas.encoder_t, dtype=float), np.asarray(meas.encoder_counts, dtype=np.int64))
        start = self._done
        for fix in meas.fixes if self.use_fixes else ():
            if fix.t_measured <= self._base[0]:
                raise ValueError(
                    f"fix measured at {fix.t_measured} s is older than the kept history "
                    f"(from {self._base[0]} s): the estimator's fix_latency_s is too short"
                )
            bisect.insort(self._fixes, (fix.t_measured, np.asarray(fix.pose, dtype=float)), key=lambda f: f[0])
            start = min(start, bisect.bisect_left([s.t_b for s in self._steps], fix.t_measured))
        self._replay(start)
        self._prune(meas.t_end)
        t, x, p = self._checkpoint(len(self._steps))
        if meas.t_end > t:  # continue the last encoder velocity (none yet: standing) and the gyro to t_end
            last = self._last
            d = _scaled(last.d, (meas.t_end - t) / (last.t_b - last.t_a)) if last else (0.0, 0.0, 0.0)
            x, p = self._predict(x, p, d, float(self._gyro_increments([t, meas.t_end])[0]), meas.t_end - t)
        self._state = (meas.t_end, x, p)
        return PoseEstimate(meas.t_end, np.array(x[:3]), np.array(p)[:3, :3])

    def _checkpoint(self, i: int) -> tuple[float, tuple, tuple]:
        """(t, x, P) after the first i kept intervals; the base for i = 0."""
        return (self._steps[i - 1].t_b, self._steps[i - 1].x, self._steps[i - 1].P) if i else self._base

    def _add_intervals(self, t: np.ndarray, counts: np.ndarray) -> None:
        """Append the encoder intervals ending at the new samples t (inputs only) and trim the gyro samples."""
        if t.size == 0:
            return
        ts = np.concatenate(([self._enc[0]], t))
        dtheta = np.diff(np.vstack((self._enc[1], counts)), axis=0) * self._quantum
        d, g, ts = (dtheta @ self._m.T).tolist(), self._gyro_increments(ts).tolist(), ts.tolist()
        self._steps += [_Interval(ts[i], ts[i + 1], tuple(d[i]), g[i]) for i in range(t.size)]
        self._last = self._steps[-1]
        self._enc = (float(t[-1]), counts[-1])
        keep = max(int(np.searchsorted(self._gyro_t, t[-1], side="right")) - 1, 0)
        self._gyro_t, self._gyro_z = self._gyro_t[keep:], self._gyro_z[keep:]

    def _gyro_increments(self, ts: np.ndarray | list[float]) -> np.ndarray:
        """Integrals [rad] of the linearly joined gyro samples (held beyond the ends) between consecutive ts."""
        ts, gt, gz = np.asarray(ts, dtype=float), self._gyro_t, self._gyro_z
        if gt.size == 0:
            return np.zeros(ts.size - 1)
        # The primitive from gt[0]: trapezoids up to the sample before t, then the partial segment.
        cum = np.concatenate(([0.0], np.cumsum(0.5 * (gz[1:] + gz[:-1]) * np.diff(gt))))
        slope = np.concatenate((np.diff(gz) / np.diff(gt), [0.0]))
        j = np.clip(np.searchsorted(gt, ts, side="right") - 1, 0, gt.size - 1)
        h = ts - gt[j]
        primitive = np.where(ts < gt[0], h * gz[0], cum[j] + h * (gz[j] + 0.5 * slope[j] * h))
        return np.diff(primitive)

    def _replay(self, start: int) -> None:
        """Recompute the states of intervals start.. from the state before them, with the fixes inside them."""
        t, x, p = self._checkpoint(start)
        fixes = [f for f in self._fixes if f[0] > t]
        j = 0
        for step in self._steps[start:]:
            t_now, span = step.t_a, step.t_b - step.t_a
            while j < len(fixes) and fixes[j][0] <= step.t_b:
                t_m, z = fixes[j]
                frac = (t_m - t_now) / span
                x, p = self._predict(x, p, _scaled(step.d, frac), step.g * frac, t_m - t_now)
                x, p = self._correct(x, p, z)
                t_now, j = t_m, j + 1
            if t_now == step.t_a:  # no fix inside: the whole interval
                x, p = self._predict(x, p, step.d, step.g, span)
            elif t_now < step.t_b:
                frac = (step.t_b - t_now) / span
                x, p = self._predict(x, p, _scaled(step.d, frac), step.g * frac, step.t_b - t_now)
            step.x, step.P = x, p
        self._done = len(self._steps)

    def _prune(self, t_end: float) -> None:
        """Forget the intervals and fixes older than the latency horizon; the last one forgotten becomes the base."""
        n = bisect.bisect_left([s.t_b for s in self._steps], t_end - self._horizon)
        n = min(n, len(self._steps))
        if n:
            old = self._steps[n - 1]
            self._base = (old.t_b, old.x, old.P)
            self._steps, self._done = self._steps[n:], self._done - n
            self._fixes = [f for f in self._fixes if f[0] > old.t_b]

    def _predict(self, x: tuple, p: tuple, d: tuple, g: float, dt: float) -> tuple[tuple, tuple]:
        """One prediction over dt [s] with body displacement d (3,) and gyro increment g [rad].

        F = [[1, 0, a, b], [0, 1, c, e], [0, 0, 1, h], [0, 0, 0, 1]] (b = e = h = 0 with the encoder heading)
        and Q = k G S G^T (G = blkdiag(c Rot, 1), S symmetric) are written out element by element.
        """
        (px, py, phi, bias), (bx, by, bphi) = x, d
        two_tau, fraction, floor, gyro_psd, bias_psd = self._noise
        dphi = g - bias * dt if self.gyro_heading else bphi
        half = 0.5 * dphi
        c = math.sin(half) / half if half else 1.0
        cs, sn = c * math.cos(phi + half), c * math.sin(phi + half)
        dx, dy = cs * bx - sn * by, sn * bx + cs * by
        speed = (math.hypot(bx, by) + self._lever * abs(bphi)) / dt
        k = two_tau * dt * (fraction * speed + floor) ** 2
        a, c_ = -dy, dx
        b, e, h = (0.5 * dt * dy, -0.5 * dt * dx, -dt) if self.gyro_heading else (0.0, 0.0, 0.0)
        (p00, p01, p02, p03), (_, p11, p12, p13), (_, _, p22, p23), (_, _, _, p33) = p
        r00, r01, r02, r03 = (
            p00 + a * p02 + b * p03,
            p01 + a * p12 + b * p13,
            p02 + a * p22 + b * p23,
            p03 + a * p23 + b * p33,
        )
        r11, r12, r13 = p11 + c_ * p12 + e * p13, p12 + c_ * p22 + e * p23, p13 + c_ * p23 + e * p33
        r22, r23 = p22 + h * p23, p23 + h * p33
        q00 = r00 + a * r02 + b * r03
        q01 = r01 + c_ * r02 + e * r03
        q02, q03 = r02 + h * r03, r03
        q11 = r11 + c_ * r12 + e * r13
        q12, q13 = r12 + h * r13, r13
        q22, q23 = r22 + h * r23, r23
        (s00, s01, s02), (s11, s12, s22) = self._shape_upper
        g00, g01, g02 = cs * s00 - sn * s01, cs * s01 - sn * s11, cs * s02 - sn * s12  # rows of G S
        g10, g11, g12 = sn * s00 + cs * s01, sn * s01 + cs * s11, sn * s02 + cs * s12
        q00 += k * (g00 * cs - g01 * sn)
        q01 += k * (g00 * sn + g01 * cs)
        q11 += k * (g10 * sn + g11 * cs)
        if self.gyro_heading:
            q22 += gyro_psd * dt
            p33 += bias_psd * dt
        else:
            q02, q12, q22 = q02 + k * g02, q12 + k * g12, q22 + k * s22
        cov = ((q00, q01, q02, q03), (q01, q11, q12, q13), (q02, q12, q22, q23), (q03, q13, q23, p33))
        return (px + dx, py + dy, phi + dphi, bias), cov

    def _correct(self, x: tuple, p: tuple, z: np.ndarray) -> tuple[tuple, tuple]:
        """The Kalman update with one pose fix z (3,)."""
        x, p = np.array(x), np.array(p)
        nu = z - x[:3]
        nu[2] = (nu[2] + math.pi) % (2.0 * math.pi) - math.pi
        k = np.linalg.solve(p[:3, :3] + self._r, p[:3, :]).T
        a = np.eye(4)
        a[:, :3] -= k
        return tuple((x + k @ nu).tolist()), tuple(map(tuple, (a @ p @ a.T + k @ self._r @ k.T).tolist()))


def _scaled(d: tuple, factor: float) -> tuple:
    return (d[0] * factor, d[1] * factor, d[2] * factor)


class OdometryEstimator(_Filter):
    """Encoders only: translation and heading from the wheel angles; covariance from the slip model."""

    gyro_heading, use_fixes = False, False


class OdometryGyroEstimator(_Filter):
    """Translation from the encoders, heading from the integrated gyro (bias not estimated, but in the covariance)."""

    gyro_heading, use_fixes = True, False


class EKFEstimator(_Filter):
    """Encoders and gyro predict, absolute fixes correct (at their measured time); state [x, y, phi, gyro bias]."""


_ESTIMATORS = dict(zip(FEEDBACK_MODES, (TruthEstimator, OdometryEstimator, OdometryGyroEstimator, EKFEstimator)))


def make_estimator(name: str, spec: SensorSpec, wheel_to_body: np.ndarray) -> Estimator:
    """The estimator called ``name`` (one of ``FEEDBACK_MODES``); an unknown name raises ConfigError."""
    if name not in _ESTIMATORS:
        raise ConfigError(f"unknown feedback {name!r}; valid: {', '.join(FEEDBACK_MODES)}")
    return _ESTIMATORS[name](spec, wheel_to_body)
