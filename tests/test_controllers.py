"""The controllers package as a whole: shared SE(2) helpers, the step-report contract, errors, other robots.

The toy robots are omni-wheel chassis with 3 and 6 wheels (3 x 3 and 3 x 6
wheel-to-body matrices): nothing in the controllers may assume four wheels.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import controllers
from controllers import (
    ANFIS,
    ANFISFormatError,
    ANFISMPCController,
    Controller,
    ControllerConfigError,
    ControllerError,
    FeedForwardController,
    MPCConfig,
    MPCController,
    StepReport,
)
from controllers.se2 import chord_twists, tracking_errors, wrap_angle
from mecanum_sim.physics.kinematics import ChassisKinematics, default_chassis_table, integrate_pose

T = 0.5


def circle(t):
    w = 2 * np.pi / 30
    return np.stack([2.5 * np.sin(w * t), 3.5 - 2.5 * np.cos(w * t), np.full_like(t, 0.5)], axis=1)


def omni_robot(n_wheels: int, radius_m: float = 0.1, lever_m: float = 0.3) -> np.ndarray:
    """Wheel-to-body matrix of n omni wheels evenly around the centre, driven tangentially."""
    alpha = 2 * np.pi * np.arange(n_wheels) / n_wheels
    wheel_from_body = np.stack([-np.sin(alpha), np.cos(alpha), np.full(n_wheels, lever_m)], axis=1) / radius_m
    return np.linalg.pinv(wheel_from_body)


MECANUM = ChassisKinematics.from_table(default_chassis_table()).body_from_wheel
REF = circle(np.arange(80) * T)


def _rotation_t(phi):
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# ------------------------------------------------------------------ se2
def test_wrap_angle_float_and_array_agree_bitwise():
    angles = np.linspace(-20.0, 20.0, 4001)
    wrapped = wrap_angle(angles)
    assert np.all((wrapped >= -np.pi) & (wrapped < np.pi))
    assert [wrap_angle(float(a)) for a in angles] == wrapped.tolist()
    assert type(wrap_angle(1.0)) is float
    assert wrap_angle(np.pi) == -np.pi


def test_tracking_errors_take_the_short_way_round():
    distance, heading = tracking_errors(np.array([1.0, 2.0, 3.1]), np.array([4.0, 6.0, -3.1]))
    assert distance == 5.0
    assert heading == pytest.approx(2 * np.pi - 6.2)


def test_chord_twist_carries_each_sample_to_the_next_on_the_discrete_model():
    ref = np.array([[0.0, 0.0, 3.0], [0.3, -0.1, -3.1], [0.5, 0.2, -2.9], [0.5, 0.2, -2.9]])
    twists = chord_twists(ref, T)
    for k in range(ref.shape[0] - 1):
        nxt = ref[k] + T * _rotation_t(ref[k, 2]) @ twists[k]  # Eq. 11's Euler step of Eq. 8
        np.testing.assert_allclose(nxt[:2], ref[k + 1, :2], atol=1e-15)
        assert wrap_angle(nxt[2] - ref[k + 1, 2]) == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_array_equal(twists[-1], 0.0)
    assert abs(twists[0, 2]) < 1.0  # +3.0 -> -3.1 rad is a small turn, not a spin the long way


# ------------------------------------------------------------------ the step-report contract
def _controllers():
    anfis = ANFIS.from_ranges([(0, 100), (-50, 50)], 2)
    return [
        MPCController(MECANUM),
        ANFISMPCController(MECANUM, anfis, (13.0, 50.0)),
        FeedForwardController(MECANUM),
    ]


@pytest.mark.parametrize("ctrl", _controllers(), ids=lambda c: c.name)
def test_every_controller_reports_the_same_fields(ctrl):
    assert isinstance(ctrl, Controller)
    assert isinstance(ctrl.name, str) and ctrl.control_period_s == T
    ctrl.reset(REF)
    report = ctrl.step(0, np.array([0.0, 0.9, 0.4]))
    assert isinstance(report, StepReport)
    assert report.u.shape == (4,) and np.all(np.isfinite(report.u))
    assert isinstance(report.q, float) and isinstance(report.ok, bool) and isinstance(report.status, str)
    assert isinstance(report.iterations, int) and isinstance(report.solve_time_s, float)
    assert report.predicted_poses is None or report.predicted_poses.shape[1] == 3


def test_the_paper_constants_are_the_defaults():
    from controllers import paper

    cfg = MPCConfig()
    assert (cfg.control_period_s, cfg.u_max, cfg.du_max, cfg.slack_max) == (0.5, 7.0, 3.0, 10.0)
    assert cfg.control_period_s == paper.CONTROL_PERIOD_S and cfg.u_max == paper.WHEEL_SPEED_LIMIT_RAD_S
    ff = FeedForwardController(MECANUM)
    assert ff.control_period_s == paper.CONTROL_PERIOD_S and ff.u_max == paper.WHEEL_SPEED_LIMIT_RAD_S


# ------------------------------------------------------------------ other robots
@pytest.mark.parametrize("n_wheels", [3, 6])
def test_mpc_tracks_with_any_number_of_wheels(n_wheels):
    M = omni_robot(n_wheels)
    ctrl = MPCController(M)
    ctrl.reset(REF)
    pose = np.array([0.0, 0.0, 0.0])
    dl = []
    for k in range(60):
        r = ctrl.step(k, pose)
        assert r.ok and r.u.shape == (n_wheels,) and r.planned_inputs.shape == (2, n_wheels)
        assert np.abs(r.u).max() <= 7.0 + 1e-9 and np.abs(r.du).max() <= 3.0 + 1e-9
        pose = integrate_pose(pose, M @ r.u, T)
        dl.append(math.hypot(*(pose[:2] - REF[k + 1, :2])))
    assert max(dl[20:]) < 1e-3


@pytest.mark.parametrize("n_wheels", [3, 6])
def test_feedforward_follows_the_chords_with_any_number_of_wheels(n_wheels):
    M = omni_robot(n_wheels)
    ff = FeedForwardController(M)
    ff.reset(REF)
    pose = REF[0].copy()
    for k in range(60):
        u = ff.step(k).u
        assert u.shape == (n_wheels,)
        np.testing.assert_allclose(M @ u, chord_twists(REF, T)[k], atol=1e-12)
        pose = integrate_pose(pose, M @ u, T)
    assert math.hypot(*(pose[:2] - REF[60, :2])) < 0.05  # arcs vs chords of a 2.5 m circle


@pytest.mark.parametrize("shape", [(3, 2), (4, 4), (3,)])
def test_a_matrix_that_is_not_3_by_n_is_refused(shape):
    for make in (MPCController, FeedForwardController):
        with pytest.raises(ControllerConfigError, match="3 x n matrix"):
            make(np.ones(shape))


# ------------------------------------------------------------------ errors
def test_one_root_error():
    assert issubclass(ANFISFormatError, ControllerError) and issubclass(ANFISFormatError, ValueError)
    assert issubclass(ControllerConfigError, ControllerError) and issubclass(ControllerError, ValueError)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: ANFIS([[0, 1]], [[1, -1]]), r"widths\[0\] must be >= 1e-100"),
        (lambda: ANFIS([[0, 1]], [[1]]), "one width per centre"),
        (lambda: ANFIS([[0, 1]], [[1, 1]], mf_type="gaussian", slopes=[[2, 2]]), "only 'bell' MFs have slopes"),
        (lambda: ANFIS([[0, 1]], [[1, 1]], mf_type="triangle"), "Available: gaussian, bell"),
        (lambda: ANFIS.from_ranges([(0, 1)], 0), "n_mfs must be integers >= 1"),
        (lambda: ANFIS.from_ranges([(1, 0)], 2), "low <= high"),
        (lambda: ANFIS.from_ranges([(0, 1)], 2).fit([[0.0], [1.0]], [0.0, 1.0], method="newton"), "Available: hybrid"),
        (lambda: ANFIS.from_ranges([(0, 1)], 2).fit([[0.0], [np.nan]], [0.0, 1.0]), "NaN/inf"),
    ],
)
def test_anfis_argument_errors_are_config_errors_that_say_what_is_valid(call, match):
    with pytest.raises(ControllerConfigError, match=match):
        call()


def test_public_import_paths():
    import importlib

    before = {
        "ANFIS",
        "ANFISFormatError",
        "ANFISMPCController",
        "ANFISMPCStep",
        "FeedForwardController",
        "ControllerConfigError",
        "ControllerError",
        "MPCConfig",
        "MPCController",
        "MPCStep",
        "REFERENCE_SELECTIONS",
    }
    assert before <= set(controllers.__all__)
    assert all(hasattr(controllers, name) for name in controllers.__all__)
    for module, names in {
        "controllers.mpc": ("MPCConfig", "MPCController", "MPCStep", "REFERENCE_SELECTIONS"),
        "controllers.anfis": ("ANFIS", "ANFISFormatError", "FitHistory", "MF_TYPES", "FIT_METHODS"),
        "controllers.anfis_mpc": ("ANFISMPCController", "ANFISMPCStep", "paper_errors"),
        "controllers.feedforward": ("FeedForwardController", "FeedForwardStep"),
        "controllers.types": ("ControllerError", "ControllerConfigError", "StepReport", "Controller"),
    }.items():
        mod = importlib.import_module(module)
        assert all(hasattr(mod, name) for name in names), module
