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


@dataclass
class _Interval:
    """One encoder interval: inputs, and the state after it (and after the fixes inside it)."""

    t_a: float
    t_b: float
    d: np.ndarray
    g: float
    x: np.ndarray | None = None
    P: np.ndarray | None = None


class _Filter:
    """Dead reckoning with optional fix updates (module docstring); the class attributes pick the estimator.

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
        self._quantum = 2.0 * math.pi / spec.encoder_counts_per_rev
        self._r = np.diag(np.square([spec.fix_sigma_xy_m, spec.fix_sigma_xy_m, spec.fix_sigma_phi_rad]) + 1e-12)
        self._horizon = spec.fix_latency_s + 2.0 / spec.encoder_rate_hz + 1e-6 if self.use_fixes else -math.inf
        self._base: tuple[float, np.ndarray, np.ndarray] | None = None

    def reset(self, pose0: np.ndarray, t0: float, wheel_counts0: np.ndarray) -> None:
        """Start at the known pose0 [m, m, rad] at t0 [s] with the encoder counts (W,) read at t0."""
        var_b = self.spec.gyro_bias_sigma**2 if self.gyro_heading else 0.0
        self._base = (float(t0), np.array([*np.asarray(pose0, dtype=float), 0.0]), np.diag([0.0, 0.0, 0.0, var_b]))
        self._steps: list[_Interval] = []
        self._fixes: list[tuple[float, np.ndarray]] = []
        self._done, self._last = 0, None
        self._enc = (float(t0), np.asarray(wheel_counts0, dtype=np.int64).reshape(self._m.shape[1]))
        self._gyro_t, self._gyro_z = np.empty(0), np.empty(0)
        self._state = self._base

    @property
    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The full state [x, y, phi, b] (4,) and its covariance (4, 4) at the last update's t_end."""
        return self._state[1].copy(), self._state[2].copy()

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
            d = self._last.d * ((meas.t_end - t) / (self._last.t_b - self._last.t_a)) if self._last else np.zeros(3)
            x, p = self._predict(x, p, d, self._gyro_increments([t, meas.t_end])[0], meas.t_end - t)
        self._state = (meas.t_end, x, p)
        return PoseEstimate(meas.t_end, x[:3].copy(), p[:3, :3].copy())

    def _checkpoint(self, i: int) -> tuple[float, np.ndarray, np.ndarray]:
        """(t, x, P) after the first i kept intervals; the base for i = 0."""
        return (self._steps[i - 1].t_b, self._steps[i - 1].x, self._steps[i - 1].P) if i else self._base

    def _add_intervals(self, t: np.ndarray, counts: np.ndarray) -> None:
        """Append the encoder intervals ending at the new samples t (inputs only) and trim the gyro samples."""
        if t.size == 0:
            return
        ts = np.concatenate(([self._enc[0]], t))
        dtheta = np.diff(np.vstack((self._enc[1], counts)), axis=0) * self._quantum
        d, g = dtheta @ self._m.T, self._gyro_increments(ts)
        self._steps += [_Interval(float(ts[i]), float(ts[i + 1]), d[i], float(g[i])) for i in range(t.size)]
        self._last = self._steps[-1]
        self._enc = (float(t[-1]), counts[-1])
        keep = max(int(np.searchsorted(self._gyro_t, t[-1], side="right")) - 1, 0)
        self._gyro_t, self._gyro_z = self._gyro_t[keep:], self._gyro_z[keep:]

    def _gyro_increments(self, ts: np.ndarray | list[float]) -> np.ndarray:
        """Integrals [rad] of the linearly joined gyro samples (held beyond the ends) between consecutive ts."""
        ts, gt, gz = np.asarray(ts, dtype=float), self._gyro_t, self._gyro_z
        if gt.size == 0:
            return np.zeros(ts.size - 1)
        knots = np.union1d(ts, gt[(gt > ts[0]) & (gt < ts[-1])])
        vals = np.interp(knots, gt, gz)
        cum = np.concatenate(([0.0], np.cumsum(0.5 * (vals[1:] + vals[:-1]) * np.diff(knots))))
        return np.diff(cum[np.searchsorted(knots, ts)])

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
                x, p = self._predict(x, p, step.d * frac, step.g * frac, t_m - t_now)
                x, p = self._correct(x, p, z)
                t_now, j = t_m, j + 1
            if t_now < step.t_b:
                frac = (step.t_b - t_now) / span
                x, p = self._predict(x, p, step.d * frac, step.g * frac, step.t_b - t_now)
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

    def _predict(self, x: np.ndarray, p: np.ndarray, d: np.ndarray, g: float, dt: float) -> tuple[np.ndarray, ...]:
        """One prediction over dt [s] with body displacement d (3,) and gyro increment g [rad]."""
        sp, (px, py, phi, bias), (bx, by, bphi) = self.spec, x.tolist(), d.tolist()
        dphi = g - bias * dt if self.gyro_heading else bphi
        half = 0.5 * dphi
        c = math.sin(half) / half if half else 1.0
        cs, sn = c * math.cos(phi + half), c * math.sin(phi + half)
        dx, dy = cs * bx - sn * by, sn * bx + cs * by
        speed = (math.hypot(bx, by) + self._lever * abs(bphi)) / dt
        k = 2.0 * sp.slip_correlation_s * dt * (sp.slip_fraction * speed + sp.slip_floor_mps) ** 2
        rot = np.array([[cs, -sn, 0.0], [sn, cs, 0.0], [0.0, 0.0, 1.0]])
        q = np.zeros((4, 4))
        if self.gyro_heading:
            f = np.array([[1.0, 0.0, -dy, 0.5 * dt * dy], [0.0, 1.0, dx, -0.5 * dt * dx], [0, 0, 1, -dt], [0, 0, 0, 1]])
            q[:2, :2] = k * (rot[:2, :2] @ self._shape[:2, :2] @ rot[:2, :2].T)
            q[2, 2], q[3, 3] = sp.gyro_noise_density**2 * dt, sp.gyro_bias_random_walk**2 * dt
        else:
            f = np.array([[1.0, 0.0, -dy, 0.0], [0.0, 1.0, dx, 0.0], [0, 0, 1, 0], [0, 0, 0, 1]])
            q[:3, :3] = k * (rot @ self._shape @ rot.T)
        return np.array([px + dx, py + dy, phi + dphi, bias]), f @ p @ f.T + q

    def _correct(self, x: np.ndarray, p: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The Kalman update with one pose fix z (3,)."""
        nu = z - x[:3]
        nu[2] = (nu[2] + math.pi) % (2.0 * math.pi) - math.pi
        k = np.linalg.solve(p[:3, :3] + self._r, p[:3, :]).T
        a = np.eye(4)
        a[:, :3] -= k
        return x + k @ nu, a @ p @ a.T + k @ self._r @ k.T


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
