"""Checking slip-affected tracking on the real MuJoCo backend: what the robot believes against what happens.

Every run is the fixed-q MPC on Path I, started on the path, fed the estimate of the named feedback; the true
errors come from the MuJoCo state, the believed ones from the estimate. Bounds are measured values with a
margin (docs/sensing.md).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mecanum_sim.runs.experiments import RolloutSpec, run_spec
from mecanum_sim.sensing import SensorSpec
from mecanum_sim.task.env import MecanumTrackEnv

ON_PATH = (0.0, 1.0, 0.5)


def rollout(**kw):
    kw = {"controller": "mpc", "initial_pose": ON_PATH, "disturbance": None, "duration": 10.0, **kw}
    return run_spec(RolloutSpec(**kw))


def position_error(result) -> np.ndarray:
    """|estimate - truth| of the position [m] at every control sample."""
    return np.hypot(*(result.estimate - result.pose)[:, :2].T)


@pytest.fixture(scope="module")
def odometry_runs():
    return {v: rollout(variant=v, feedback="odometry") for v in ("default", "low_friction")}


def test_with_odometry_the_true_error_grows_with_slip_while_the_believed_error_stays_small(odometry_runs):
    default, low = odometry_runs["default"], odometry_runs["low_friction"]
    half = len(default.t) // 2
    for r in (default, low):
        assert r.termination_reason == "duration"
        assert np.max(r.belief_dl[half:]) < 1.0  # the robot believes it tracks within 1 cm ...
        assert r.dl[-1] > 4.0  # ... while it is centimetres off the path
    assert low.dl[-1] > 1.3 * default.dl[-1]  # more slip on the low-friction floor, more true error
    assert position_error(low)[-1] > 1.3 * position_error(default)[-1]


def test_the_push_is_invisible_to_odometry_and_visible_with_the_fix():
    pushed = {fb: rollout(feedback=fb, duration=8.0, disturbance="0.2,4") for fb in ("odometry", "ekf")}
    after = pushed["odometry"].t > 5.0  # the 0.2 m push at 4 s has ended
    odometry, ekf = (position_error(pushed[fb])[after] for fb in ("odometry", "ekf"))
    assert odometry.min() > 0.15  # dead reckoning never learns of the 0.2 m push
    assert np.max(pushed["odometry"].belief_dl[after]) < 2.0  # and believes it is still on the path
    assert ekf.max() < 0.04  # the fixes pull the estimate back within a second
    assert pushed["ekf"].dl[-1] < 0.25 * pushed["odometry"].dl[-1]  # so the controller brings the robot back


def test_with_the_ekf_the_true_error_is_bounded_near_the_fix_sigma():
    spec = SensorSpec()
    r = rollout(feedback="ekf", variant="low_friction")
    assert r.termination_reason == "duration"
    error = position_error(r)
    assert np.sqrt(np.mean(error**2)) < 1.5 * spec.fix_sigma_xy_m
    assert error.max() < 3.0 * spec.fix_sigma_xy_m
    assert np.max(r.dl[len(r.t) // 2 :]) < 100 * 3.0 * spec.fix_sigma_xy_m  # true tracking error [cm]


def test_on_the_kinematic_backend_odometry_equals_truth_within_quantisation():
    r = rollout(backend="kinematic", feedback="odometry", duration=15.0)
    radius = float(np.max(MecanumTrackEnv(backend="kinematic", duration=1.0).robot.geometry.rolling_radius))
    quantum_m = radius * 2.0 * math.pi / SensorSpec().encoder_counts_per_rev  # one count of wheel travel
    assert position_error(r).max() < 5.0 * quantum_m
    assert np.max(np.abs((r.estimate - r.pose)[:, 2])) < 5.0 * quantum_m / 0.29  # over the wheel lever arm
    # Without quantisation, and with encoder samples on every period end (the command changes there), exact:
    ideal = {**SensorSpec.ideal().to_dict(), "encoder_rate_hz": 250.0}
    assert position_error(rollout(backend="kinematic", feedback="odometry", sensors=ideal, duration=15.0)).max() < 1e-9
