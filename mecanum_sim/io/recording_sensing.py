"""What the robot sensed and believed, in a Rerun recording (with :mod:`mecanum_sim.io.recording`).

Logged only when the rollout simulated its sensors (``feedback`` other than ``"truth"``):

* ``world/estimate``: the estimated trajectory of P, one segment per control step (accumulated up to the
  cursor like the true trajectory); ``world/estimate_cov``: the 2-sigma ellipse of the estimate's position
  covariance at each control step; ``world/fixes``: the absolute fixes as points, each shown from the time
  it reached the robot;
* ``belief/{dl,dphi}``: the errors the robot believed (estimate against reference),
  ``estimate_error/{position_cm,heading}``: estimate minus truth;
* the raw sensor streams at their own sample times: ``sensors/encoder/<wheel>`` (counts),
  ``sensors/encoder_rate/<wheel>`` (counts/s between samples), ``sensors/gyro_z`` [rad/s],
  ``sensors/accel/{x,y,z}`` [m/s^2].
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from mecanum_sim.io.recording_scene import ESTIMATE, FIXES, time_index
from mecanum_sim.physics.kinematics import wrap_angle

__all__ = ["log_sensing"]

_Z = 0.008  # the estimate is drawn just above the true trajectory [m]
_ELLIPSE_POINTS = 33
_ESTIMATE_COLOR = (0, 170, 120)
_FIX_COLOR = (250, 200, 0)
_AXES = ("x", "y", "z")
_COLORS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40)]


def log_sensing(rec: rr.RecordingStream, result, wheels: tuple[str, ...]) -> None:
    """Log the estimate, its covariance, the fixes and the raw sensor streams of ``result`` (if simulated)."""
    if result.measurements is None:
        return
    period = float(result.metadata["control_period_s"])
    _log_estimate(rec, result, period)
    _log_belief(rec, result, period)
    _log_raw(rec, result.measurements, period, wheels)


def _strips(rec: rr.RecordingStream, entity: str, index: list, strips: np.ndarray) -> None:
    rec.send_columns(
        entity, indexes=index, columns=rr.LineStrips3D.columns(strips=list(strips)).partition([1] * len(strips))
    )


def _log_estimate(rec: rr.RecordingStream, result, period: float) -> None:
    est = np.column_stack([result.estimate[:, :2], np.full(len(result.t), _Z)])
    if len(est) > 1:
        _strips(rec, ESTIMATE, time_index(result.t[1:], period), np.stack([est[:-1], est[1:]], axis=1))
    rec.log(ESTIMATE, rr.LineStrips3D.from_fields(colors=[_ESTIMATE_COLOR], radii=[0.008]), static=True)
    angle = np.linspace(0.0, 2.0 * np.pi, _ELLIPSE_POINTS)
    circle = np.stack([np.cos(angle), np.sin(angle)])  # (2, P)
    values, vectors = np.linalg.eigh(result.estimate_cov[:, :2, :2])
    axes = vectors * (2.0 * np.sqrt(np.clip(values, 0.0, None)))[:, None, :]  # 2-sigma semi-axes as columns
    rims = np.einsum("kij,jp->kpi", axes, circle) + result.estimate[:, None, :2]
    rims = np.concatenate([rims, np.full((*rims.shape[:2], 1), _Z)], axis=2)
    _strips(rec, "world/estimate_cov", time_index(result.t, period), rims)
    rec.log("world/estimate_cov", rr.LineStrips3D.from_fields(colors=[_ESTIMATE_COLOR], radii=[0.003]), static=True)
    fixes = [f for m in result.measurements for f in m.fixes]
    if fixes:
        t = np.array([f.t_available for f in fixes])
        pts = np.array([[f.pose[0], f.pose[1], _Z] for f in fixes])
        rec.send_columns(FIXES, indexes=time_index(t, period), columns=rr.Points3D.columns(positions=pts))
        rec.log(FIXES, rr.Points3D.from_fields(colors=[_FIX_COLOR], radii=[0.012]), static=True)


def _series(rec: rr.RecordingStream, entity: str, index: list, values, name: str, color=None) -> None:
    rec.send_columns(entity, indexes=index, columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))
    rec.log(entity, rr.SeriesLines(names=[name], colors=None if color is None else [color]), static=True)


def _log_belief(rec: rr.RecordingStream, result, period: float) -> None:
    index = time_index(result.t, period)
    error = result.estimate - result.pose
    _series(rec, "belief/dl", index, result.belief_dl, "believed dl (estimate vs reference) [cm]", (214, 39, 40))
    _series(rec, "belief/dphi", index, result.belief_dphi, "believed dphi [0.01 rad]", (31, 119, 180))
    distance_cm = 100.0 * np.hypot(error[:, 0], error[:, 1])
    _series(rec, "estimate_error/position_cm", index, distance_cm, "|estimate - truth| [cm]", _ESTIMATE_COLOR)
    _series(rec, "estimate_error/heading", index, wrap_angle(error[:, 2]), "estimate - truth heading [rad]")


def _log_raw(rec: rr.RecordingStream, measurements: list, period: float, wheels: tuple[str, ...]) -> None:
    enc_t = np.concatenate([m.encoder_t for m in measurements])
    if enc_t.size:
        counts = np.concatenate([m.encoder_counts for m in measurements]).astype(float)
        rates = np.diff(counts, axis=0) / np.diff(enc_t)[:, None]
        for i, (wheel, color) in enumerate(zip(wheels, _COLORS)):
            _series(
                rec, f"sensors/encoder/{wheel}", time_index(enc_t, period), counts[:, i], f"{wheel} [counts]", color
            )
            if len(rates):
                index = time_index(enc_t[1:], period)
                _series(rec, f"sensors/encoder_rate/{wheel}", index, rates[:, i], f"{wheel} [counts/s]", color)
    gyro_t = np.concatenate([m.gyro_t for m in measurements])
    if gyro_t.size:
        index = time_index(gyro_t, period)
        _series(rec, "sensors/gyro_z", index, np.concatenate([m.gyro_z for m in measurements]), "gyro z [rad/s]")
        accel = np.concatenate([m.accel for m in measurements])
        for i, (axis, color) in enumerate(zip(_AXES, _COLORS)):
            _series(rec, f"sensors/accel/{axis}", index, accel[:, i], f"accelerometer {axis} [m/s^2]", color)
