"""Behaviour of the PID, fuzzy-PID and preview-point baselines on an ideal kinematic plant (no MuJoCo).

The plant holds the body twist M u over each period and integrates it in
closed form on SE(2); M is the default chassis' (wheels at alpha = 45, 135,
-135, -45 deg, l = 0.291 m, r = 0.127 m, J2 = r cos(gamma) = r sin(alpha)),
which matches the MuJoCo model's matrix to 0.1 %. Bounds sit 2-5x above the
values measured at each test, so an off-by-one reference index, a missing or
wrongly rotated feed-forward, per-wheel clipping or a lost anti-windup fails them.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest

from controllers import (
    Controller,
    ControllerConfigError,
    ControllerError,
    FeedForwardController,
    FuzzyPIDController,
    PIDController,
    PreviewPointController,
    StepReport,
    fuzzy_pid,
    pid,
    preview,
)

ALPHA = np.deg2rad([45.0, 135.0, -135.0, -45.0])
J1 = np.stack([np.sin(ALPHA), -np.cos(ALPHA), np.full(4, -0.291)], axis=1)
M = np.linalg.pinv(J1 / (0.127 * np.sin(ALPHA))[:, None])
U_MAX = 7.0
KINDS = {"pid": PIDController, "fuzzy-pid": FuzzyPIDController, "preview": PreviewPointController}
MODULES = {PIDController: pid, FuzzyPIDController: fuzzy_pid, PreviewPointController: preview}


def integrate(pose: np.ndarray, twist: np.ndarray, dt: float) -> np.ndarray:
    """Exact pose after a constant body twist held for dt."""
    vx, vy, om = twist
    d = om * dt
    a, b = (dt, dt * d / 2) if abs(d) < 1e-9 else (math.sin(d) / om, (1 - math.cos(d)) / om)
    dx, dy = a * vx - b * vy, b * vx + a * vy
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.array([pose[0] + c * dx - s * dy, pose[1] + s * dx + c * dy, pose[2] + d])


def circle(T: float) -> np.ndarray:
    """The paper's circle (Path I), 30 s sampled at T."""
    t = np.arange(round(30 / T) + 1) * T
    w = 2 * np.pi / 30
    return np.stack([2.5 * np.sin(w * t), 3.5 - 2.5 * np.cos(w * t), np.full_like(t, 0.5)], axis=1)


def line(T: float) -> np.ndarray:
    """A straight line at 0.4 m/s with a constant heading, 30 s sampled at T."""
    t = np.arange(round(30 / T) + 1) * T
    return np.stack([0.4 * t * math.cos(0.3), 0.4 * t * math.sin(0.3), np.full_like(t, 0.2)], axis=1)


def run(controller, ref, start=(0.0, 0.0, 0.0), realised=1.0):
    """Distance errors (K,), heading errors (K,) and commands (K-1, 4); the plant realises a fraction of the twist."""
    controller.reset(ref)
    poses, commands = [np.array(start, dtype=float)], []
    for k in range(len(ref) - 1):
        commands.append(controller.step(k, poses[-1]).u)
        poses.append(integrate(poses[-1], realised * (M @ commands[-1]), controller.control_period_s))
    err = ref - np.array(poses)
    return np.hypot(err[:, 0], err[:, 1]), np.abs((err[:, 2] + np.pi) % (2 * np.pi) - np.pi), np.array(commands)


# Measured max error after 10 s from [0, 0, 0] (T = 0.5 / 0.05): pid 4.2 / 9.0 mm, fuzzy-pid 1.0 / 4.5 mm,
# heading <= 2.2 mrad; the preview law is deadbeat on this plant (constant heading: the twist moves on the chord).
@pytest.mark.parametrize("T", [0.5, 0.05])
@pytest.mark.parametrize("kind, bound_m", [("pid", 0.02), ("fuzzy-pid", 0.01), ("preview", 1e-3)])
def test_tracks_the_paper_circle_from_the_origin_within_the_limits(kind, bound_m, T):
    c = KINDS[kind](M, T, U_MAX)
    assert isinstance(c, Controller) and c.name == kind
    d, h, u = run(c, circle(T))
    after = round(10 / T)
    assert d[0] > 0.9 and d[after:].max() < bound_m and h[after:].max() < 0.01
    assert np.abs(u).max() <= U_MAX * (1 + 1e-12)
    assert np.abs(u).max() > 0.99 * U_MAX  # the 1 m start offset saturates, so the limit was exercised


# Measured from ref[0] + [0.3, -0.2, 0.3] (d0 = 0.36 m), T = 0.5: pid 50 mm at 3 s (integral overshoot),
# 6.6 mm after 10 s; fuzzy-pid 1.3 mm and 0.4 mm.
@pytest.mark.parametrize("kind", KINDS)
def test_an_offset_start_decays(kind):
    ref = circle(0.5)
    d, h, _ = run(KINDS[kind](M, 0.5, U_MAX), ref, start=ref[0] + [0.3, -0.2, 0.3])
    assert d[6] < 0.2 * d[0] and d[20:].max() < 0.05 * d[0] and h[20:].max() < 0.02


def test_zero_gains_reduce_the_pid_to_the_feedforward():
    ref = circle(0.5)
    zero = {k: 0.0 for k in ("kp_xy", "ki_xy", "kd_xy", "kp_phi", "ki_phi", "kd_phi")}
    _, _, u_pid = run(PIDController(M, 0.5, U_MAX, **zero), ref, start=ref[0])
    ff = FeedForwardController(M, 0.5, U_MAX)
    ff.reset(ref)
    np.testing.assert_allclose(u_pid, [ff.step(k).u for k in range(len(ref) - 1)], atol=1e-12)


# Measured on the line with 95 % of the twist realised: steady error 17.5 mm with ki = 0, < 0.1 mm with the defaults.
@pytest.mark.parametrize("kind", ["pid", "fuzzy-pid"])
def test_the_integral_removes_a_constant_slip_bias(kind):
    ref = line(0.5)
    with_i, _, _ = run(KINDS[kind](M, 0.5, U_MAX), ref, start=ref[0], realised=0.95)
    without, _, _ = run(KINDS[kind](M, 0.5, U_MAX, ki_xy=0.0, ki_phi=0.0), ref, start=ref[0], realised=0.95)
    assert without[-20:].min() > 0.01
    assert with_i[-20:].max() < 0.1 * without[-20:].min()


def test_reset_clears_the_integrators():
    c = PIDController(M, 0.5, U_MAX)
    first = run(c, line(0.5), realised=0.9)[2]
    np.testing.assert_array_equal(run(c, line(0.5), realised=0.9)[2], first)


def test_a_saturated_command_keeps_its_direction():
    c = PreviewPointController(M, 0.5, U_MAX)
    c.reset(circle(0.5))
    pose = np.array([5.0, -3.0, 1.0])
    step = c.step(0, pose)
    assert isinstance(step, StepReport) and step.status == "saturated"
    e = circle(0.5)[1] - pose
    cph, sph = math.cos(pose[2]), math.sin(pose[2])
    wanted = np.linalg.pinv(M) @ np.array([cph * e[0] + sph * e[1], -sph * e[0] + cph * e[1], e[2]]) / 0.5
    np.testing.assert_allclose(step.u, wanted * U_MAX / np.abs(wanted).max(), atol=1e-12)


def test_preview_holds_the_last_sample_and_lookahead_cuts_corners():
    ref = circle(0.5)
    c = PreviewPointController(M, 0.5, U_MAX, lookahead=3)
    c.reset(ref)
    pose = ref[-2] + [0.01, 0.02, 0.0]
    target = PreviewPointController(M, 0.5, U_MAX, gain=0.25)  # 1/(1+3) of the deadbeat step to the last sample
    target.reset(ref)
    np.testing.assert_allclose(c.step(len(ref) - 2, pose).u, target.step(len(ref) - 2, pose).u, atol=1e-12)
    steady = run(PreviewPointController(M, 0.5, U_MAX, lookahead=2), ref)[0][20:50]
    assert steady.min() > 0.05  # measured 79.5 mm inside the circle; lookahead 0 tracks it exactly


def test_the_fuzzy_schedule_is_monotone_in_the_error():
    c = FuzzyPIDController(M, 0.5, U_MAX, kp_scale_max=2.0, error_scale_m=0.2)
    for rate in (0.0, 0.05, 0.1, 0.5):
        s_p = [c.schedule(d, rate)[0] for d in np.linspace(0.0, 0.3, 31)]
        assert np.all(np.diff(s_p) >= 0) and s_p[-1] == pytest.approx(2.0)
    assert c.schedule(0.0, 0.0) == (1.0, 1.0) and c.schedule(0.3, 0.0)[1] == 0.0
    assert c.schedule(0.0, 1.0)[1] < c.schedule(0.0, 0.0)[1]  # closing in fast: less integral
    large, small = c.gains(np.array([0.5, 0.0, 0.0]), None), c.gains(np.array([0.01, 0.0, 0.0]), None)
    assert np.all(large[0] > small[0]) and np.all(large[1] <= small[1])


@pytest.mark.parametrize("cls", MODULES)
def test_tunable_ranges_name_keywords_and_build_valid_controllers(cls):
    tunable = MODULES[cls].TUNABLE
    keywords = inspect.signature(cls).parameters.keys() | inspect.signature(PIDController).parameters.keys()
    assert tunable and set(tunable) <= keywords
    for low, high, log in tunable.values():
        assert low < high and (low > 0 or not log)
    for corner in (0, 1):
        for T in (0.5, 0.05):
            c = cls(M, T, U_MAX, **{k: v[corner] for k, v in tunable.items()})
            assert np.abs(run(c, circle(0.5)[:9])[2]).max() <= U_MAX * (1 + 1e-12)


@pytest.mark.parametrize(
    "cls, kwargs, match",
    [
        (PIDController, {"kp_xy": -1.0}, r"kp_xy must be a finite number >= 0, got -1.0"),
        (PIDController, {"ki_phi": float("nan")}, "ki_phi must be a finite number >= 0"),
        (PIDController, {"kd_xy": float("inf")}, "kd_xy must be a finite number >= 0"),
        (PIDController, {"i_max_xy": "big"}, "i_max_xy must be a finite number >= 0, got 'big'"),
        (FuzzyPIDController, {"kp_scale_max": 0.5}, "kp_scale_max must be a finite number >= 1"),
        (FuzzyPIDController, {"error_scale_m": 0.0}, "error_scale_m must be a finite number > 0"),
        (FuzzyPIDController, {"kp_phi": -0.1}, "kp_phi must be a finite number >= 0"),
        (PreviewPointController, {"gain": -0.5}, "gain must be a finite number >= 0"),
        (PreviewPointController, {"lookahead": 1.5}, r"lookahead must be an integer >= 0 \(samples\), got 1.5"),
        (PreviewPointController, {"lookahead": -1}, "lookahead must be an integer >= 0"),
        (PIDController, {"control_period_s": 0.0}, "control_period_s must be a positive time"),
    ],
)
def test_bad_parameters_raise_config_errors_that_say_what_is_valid(cls, kwargs, match):
    with pytest.raises(ControllerConfigError, match=match):
        cls(M, **kwargs)


@pytest.mark.parametrize("cls", MODULES)
def test_step_outside_the_reference_or_before_reset_raises(cls):
    c = cls(M)
    with pytest.raises(ControllerError, match="before reset"):
        c.step(0, [0.0, 0.0, 0.0])
    c.reset(circle(0.5)[:5])
    for k in (-1, 4):
        with pytest.raises(ControllerError, match=r"valid 0\.\.3"):
            c.step(k, [0.0, 0.0, 0.0])
    with pytest.raises(ControllerError, match="pose must be a finite"):
        c.step(0, [0.0, float("nan"), 0.0])
