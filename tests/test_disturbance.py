"""The push: requested displacement = realised displacement against the unpushed run, on both backends.

The measurement point (see ``mecanum_sim.physics.disturbance``) is the end of the
pulse, ``PushReport.end_time_s``; the env's frames (100 Hz, every 5th physics
step) sample the chassis there. Each pushed run is compared with a separate
run of the same env without the push and with the same actions.
"""

from __future__ import annotations

import functools
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from mecanum_sim.errors import ConfigError
from mecanum_sim.physics.disturbance import Disturbance, PushReport, check_push_fits, parse_disturbance
from mecanum_sim.physics.push import MAX_TILT_RAD, apply_jump, apply_push, plan_push, start_push
from mecanum_sim.runs.experiments import RolloutSpec, make_env, run_spec
from mecanum_sim.task.env import MecanumTrackEnv

#: Accepted relative miss of the realised displacement, per floor (the issue's acceptance bounds).
FLOORS = {"default": 0.05, "low_friction": 0.10}
#: Body twist of the open-loop drive [m/s, m/s, rad/s] (a slow diagonal drive while turning).
DRIVE = np.array([0.2, 0.1, 0.2])
#: Bound on the heading kick of a pure-translation push [rad] (measured: below 1e-3).
PURE_KICK_BOUND = 2e-3
START = np.array([0.0, 0.0, 0.3])  # heading 0.3 rad: the push directions are not along the body axes


def _open_loop(disturbance, variant="default", duration=1.5, action=None):
    """An open-loop episode (constant wheel command) with frames at 100 Hz; returns (env, push report, poses)."""
    env = MecanumTrackEnv(
        disturbance=disturbance,
        variant=variant,
        duration=duration,
        initial_pose=START,
        frame_rate=100.0,
        max_distance_error=None,
    )
    if action is None:
        action = env.kinematics.wheel_from_body @ DRIVE
    _, info = env.reset(seed=0)
    push, poses = None, [info["pose"]]
    while not env.done:
        _, _, _, _, info = env.step(action)
        push = info.get("push", push)
        poses.append(info["pose"])
    return env, push, np.array(poses)


@functools.cache
def _counterfactual(variant: str, duration: float = 1.5):
    env, _, poses = _open_loop(None, variant, duration)
    return env.frames, poses


def _relative_at(env, frames0, t: float) -> tuple[np.ndarray, float]:
    """Chassis position and heading relative to the unpushed run at frame time ``t``: ((dx, dy) [m], dphi [rad])."""
    k = int(np.argmin(np.abs(env.frames.t - t)))
    assert abs(env.frames.t[k] - t) < 1e-9, "the measurement point must be a frame"
    body = env.robot.index.body
    rel = env.frames.xpos[k, body, :2] - frames0.xpos[k, body, :2]
    return rel, float(_yaw(env.frames.xquat[k, body]) - _yaw(frames0.xquat[k, body]))


def _yaw(q) -> float:
    """Heading [rad] of a (w, x, y, z) quaternion, as the env reads it."""
    return float(np.arctan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2)))


def _direction(angle_deg: float) -> tuple[float, float]:
    a = np.radians(angle_deg)
    return float(np.cos(a)), float(np.sin(a))


@functools.cache
def _driving(variant: str) -> MecanumTrackEnv:
    """An env 1 s into an open-loop drive (the state every grid push starts from)."""
    env = MecanumTrackEnv(disturbance=None, variant=variant, initial_pose=START, max_distance_error=None)
    env.reset(seed=0)
    for _ in range(2):
        env.step(env.kinematics.wheel_from_body @ DRIVE)
    return env


def _pushed_and_plain(env, dist: Disturbance) -> tuple[PushReport, np.ndarray, np.ndarray]:
    """Copies of ``env``'s physics with the push applied as a backend must (apply_push) and without it,
    stepped through the pulse; returns the report and both final (x, y, yaw)."""
    m, body, q = env.model, env.robot.index.body, env.robot.index.qpos
    pushed, plain = mujoco.MjData(m), mujoco.MjData(m)
    mujoco.mj_copyData(pushed, m, env.data)
    mujoco.mj_copyData(plain, m, env.data)
    report = apply_push(m, pushed, body, q, dist)
    mujoco.mj_step(m, plain, nstep=report.pulse_steps)
    return report, *(np.array([d.qpos[q], d.qpos[q + 1], _yaw(d.qpos[q + 3 : q + 7])]) for d in (pushed, plain))


@pytest.mark.parametrize("variant", list(FLOORS))
@pytest.mark.parametrize("angle_deg", [0, 90, 225])
@pytest.mark.parametrize("magnitude", [0.05, 0.2, 0.5, 1.0])
def test_open_loop_push_realises_the_requested_displacement(magnitude, angle_deg, variant):
    """Wheel commands held (the servos keep the drive's speeds); measured at the end of the pulse."""
    dist = Disturbance(magnitude, direction=_direction(angle_deg))
    plan, pushed, plain = _pushed_and_plain(_driving(variant), dist)
    rel = pushed[:2] - plain[:2]
    assert np.linalg.norm(rel - dist.offset) <= FLOORS[variant] * magnitude
    # With the commands held the realised push is the plan's prediction, bit for bit.
    np.testing.assert_array_equal(rel, plan.predicted_offset)
    assert pushed[2] - plain[2] == pytest.approx(plan.heading_kick_rad, abs=1e-12)
    assert plan.pulse_steps == 150 and plan.max_tilt_rad < MAX_TILT_RAD


def test_live_push_with_commands_held_replays_the_plan():
    env = _driving("default")
    m, body = env.model, env.robot.index.body
    d = mujoco.MjData(m)
    mujoco.mj_copyData(d, m, env.data)
    plan = plan_push(m, d, body, env.robot.index.qpos, Disturbance(0.2, direction=_direction(225)))
    live, applied = start_push(m, d, plan), []
    while live is not None:
        wrench, live = live.advance(m, d)
        applied.append(wrench)
        d.xfrc_applied[body] = wrench
        mujoco.mj_step(m, d)
    np.testing.assert_array_equal(np.array(applied), plan.wrenches)
    assert [plan.wrench(i).tolist() for i in (0, 149)] == [applied[0].tolist(), applied[149].tolist()]


@pytest.mark.parametrize("variant, angle_deg", [("default", 225), ("low_friction", 90)])
def test_env_applies_the_push_at_its_time(variant, angle_deg):
    """The env end to end: pushed episode vs the same episode without the push, at the pulse's end (1.3 s)."""
    dist = Disturbance(0.2, time_s=1.0, direction=_direction(angle_deg))
    env, push, poses = _open_loop(dist, variant)
    frames0, poses0 = _counterfactual(variant)
    rel, dphi = _relative_at(env, frames0, push.end_time_s)
    assert np.linalg.norm(rel - dist.offset) <= FLOORS[variant] * 0.2
    np.testing.assert_array_equal(rel, push.predicted_offset)
    assert dphi == pytest.approx(push.heading_kick_rad, abs=1e-12)
    assert push.end_time_s == pytest.approx(1.3)
    assert np.array_equal(poses[:3], poses0[:3])  # untouched before the push (t <= 1 s)


@pytest.mark.parametrize("variant", list(FLOORS))
def test_pure_translation_does_not_turn_the_chassis(variant):
    dist = Disturbance(0.5, direction=(1.0, 0.0), pure_translation=True)  # the paper's X
    plan, pushed, plain = _pushed_and_plain(_driving(variant), dist)
    assert abs(pushed[2] - plain[2]) < PURE_KICK_BOUND and abs(plan.heading_kick_rad) < PURE_KICK_BOUND
    assert np.linalg.norm(pushed[:2] - plain[:2] - dist.offset) <= FLOORS[variant] * 0.5
    assert plan.peak_torque_nm > 0
    # Without the counter-torque the same push turns the chassis measurably (contact physics).
    env = _driving(variant)
    free = plan_push(
        env.model, env.data, env.robot.index.body, env.robot.index.qpos, replace(dist, pure_translation=False)
    )
    assert abs(free.heading_kick_rad) > 5 * PURE_KICK_BOUND


def test_heading_kick_needs_asymmetry():
    """Mirror symmetry: a push along a body axis from an exactly symmetric state does not turn the chassis;
    1 mrad of heading off the axis is enough for a kick of tens of mrad (the balance is fragile)."""
    kick = {}
    for heading in (0.0, 1e-3):
        env = MecanumTrackEnv(
            disturbance=None, initial_pose=np.array([0.0, 0.0, heading]), max_distance_error=None, randomization="none"
        )
        env.reset(seed=0)
        env.step(np.zeros(4))
        for angle in (0, 90):
            dist = Disturbance(0.2, direction=_direction(angle))
            kick[heading, angle] = plan_push(
                env.model, env.data, env.robot.index.body, env.robot.index.qpos, dist
            ).heading_kick_rad
    assert abs(kick[0.0, 0]) < 1e-6 and abs(kick[0.0, 90]) < 1e-6
    assert abs(kick[1e-3, 0]) > 1e-2


@pytest.mark.parametrize("pure, period", [(False, 0.5), (True, 0.5), (False, 0.1)])
def test_closed_loop_push_with_mpc(pure, period):
    """Path I under the MPC, a 0.2 m push in X at 2 s; counterfactual: the same commands, no push.

    At T = 0.1 s the controller changes the commands twice during the 0.3 s pulse.
    """
    dist = {"displacement_m": 0.2, "time_s": 2.0, "pure_translation": pure}
    spec = RolloutSpec(
        path="circle", controller="mpc", disturbance=dist, duration=2.5, control_period=period, frame_rate=100.0
    )
    pushed = run_spec(spec)
    env = make_env(replace(spec, disturbance=None))
    env.reset(seed=spec.seed)
    for command in pushed.commands:
        env.step(command)
    push = pushed.push
    assert push.mode == "pulse" and push.peak_force_n > 0 and push.end_time_s == pytest.approx(2.3)
    k = int(round(push.end_time_s * 100))
    body = env.robot.index.body
    rel = pushed.frames.xpos[k, body, :2] - env.frames.xpos[k, body, :2]
    assert np.linalg.norm(rel - [0.2, 0.0]) <= 0.05 * 0.2
    if period == 0.5:  # commands held through the pulse: exactly the plan
        np.testing.assert_array_equal(rel, push.predicted_offset)
    if pure:
        # Without a heading kick the controller's next sample (2.5 s) sees the same push.
        rel_sample = pushed.pose[-1, :2] - env.unwrapped.physics.state.pose[:2]
        assert np.linalg.norm(rel_sample - [0.2, 0.0]) <= 0.05 * 0.2
        assert abs(push.heading_kick_rad) < PURE_KICK_BOUND


def test_jump_mode_is_an_exact_translation():
    dist = Disturbance(0.3, time_s=1.0, direction=_direction(225), mode="jump")
    env, push, poses = _open_loop(dist)
    _, poses0 = _counterfactual("default")
    assert push.mode == "jump" and push.pulse_steps == 0 and push.peak_force_n == 0.0
    np.testing.assert_allclose(
        poses[3:, :2] - poses0[3:, :2], np.broadcast_to(dist.offset, (len(poses) - 3, 2)), atol=1e-9
    )
    np.testing.assert_allclose(poses[3:, 2], poses0[3:, 2], atol=1e-9)
    assert np.array_equal(poses[:3], poses0[:3])


def test_apply_jump_moves_only_the_position():
    env = MecanumTrackEnv(disturbance=None, max_distance_error=None)
    env.reset(seed=0)
    env.step(np.ones(4))
    m, d = env.model, env.data
    qpos, qvel = d.qpos.copy(), d.qvel.copy()
    apply_jump(m, d, env.robot.index.qpos, (0.1, -0.2))
    q = env.robot.index.qpos
    np.testing.assert_array_equal(d.qpos[q : q + 2], qpos[q : q + 2] + [0.1, -0.2])
    np.testing.assert_array_equal(np.delete(d.qpos, [q, q + 1]), np.delete(qpos, [q, q + 1]))
    np.testing.assert_array_equal(d.qvel, qvel)
    assert d.xpos[env.robot.index.body][0] == pytest.approx(qpos[q] + 0.1)  # mj_forward refreshed the kinematics


def test_kinematic_backend_gives_the_same_meaning():
    pushed = MecanumTrackEnv(
        backend="kinematic", disturbance={"displacement_m": 0.2, "time_s": 1.0, "direction": (0, 1)}, duration=1.5
    )
    plain = MecanumTrackEnv(backend="kinematic", disturbance=None, duration=1.5)
    out = []
    for env in (pushed, plain):
        env.reset(seed=0)
        for _ in range(3):
            _, _, _, _, info = env.step(np.ones(4))
        out.append(info)
    np.testing.assert_allclose(out[0]["pose"][:2] - out[1]["pose"][:2], [0.0, 0.2], atol=1e-12)


def test_plan_leaves_the_data_untouched_and_reports_the_interface():
    env = MecanumTrackEnv(disturbance=None, max_distance_error=None)
    env.reset(seed=0)
    env.step(np.ones(4))
    m, d = env.model, env.data
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    before = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, before, spec)
    report = plan_push(m, d, env.robot.index.body, env.robot.index.qpos, Disturbance(0.2))
    after = np.empty_like(before)
    mujoco.mj_getState(m, d, after, spec)
    assert np.array_equal(before, after)
    assert isinstance(report, PushReport) and report.pulse_steps == 150
    assert report.wrench(0).shape == (6,) and np.all(np.isfinite(report.wrenches))
    with pytest.raises(IndexError):
        report.wrench(150)
    assert report.cpu_time_s < 1.0


def test_push_reports_the_heading_kick_in_info():
    env = MecanumTrackEnv(
        disturbance={"displacement_m": 0.2, "time_s": 0.5, "direction": (1, 1)}, duration=1.0, initial_pose=START
    )
    env.reset(seed=0)
    env.step(np.zeros(4))
    _, _, _, _, info = env.step(np.zeros(4))
    assert info["push_heading_kick_rad"] == info["push"].heading_kick_rad != 0.0


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (
            {"disturbance": {"displacement_m": 0.2, "time_s": 29.8}},
            r"lasts until t = 30.1 s .* push at t <= 29.7 s or run for >= 30.5 s",
        ),
        (
            {"disturbance": {"displacement_m": 0.2, "time_s": 29.999, "mode": "jump"}},
            r"not before the episode.s end at t = 30 s; push at t < 30 s",
        ),  # on no physics step of it
        (
            {"disturbance": "0.2,10.1", "duration": 10.2},
            r"lasts until t = 10.4 s .* episode's end at t = 10 s",
        ),  # 20 periods of 0.5 s
        (
            {"disturbance": "paper", "duration": 10.2},
            r"the push at t = 10 s lasts until t = 10.3 s",
        ),  # refused, not dropped
        ({"disturbance": {"displacement_m": 3.0}}, r"displacement_m must be in \(0, 2\] m"),
        ({"disturbance": {"displacement_m": 0.2, "mode": "slide"}}, "mode must be 'pulse' or 'jump'"),
        ({"disturbance": {"displacement_m": 0.2, "pulse_s": "0.3"}}, r"pulse_s must be in \[0.01, 1\] s"),
    ],
)
def test_pushes_that_cannot_complete_are_refused(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        MecanumTrackEnv(**kwargs)


def _plan_from_rest(dist, variant="default"):
    env = MecanumTrackEnv(disturbance=None, variant=variant, initial_pose=START, max_distance_error=None)
    env.reset(seed=0)
    env.step(np.zeros(4))
    return plan_push(env.model, env.data, env.robot.index.body, env.robot.index.qpos, dist)


def test_check_push_fits_accepts_a_pulse_ending_at_the_end():
    check_push_fits(Disturbance(0.2, time_s=29.7), 30.0, 0.002)
    check_push_fits(Disturbance(0.2, time_s=29.99, mode="jump"), 30.0, 0.002)
    check_push_fits(None, 1.0, 0.002)
    # The paper's push is not part of an episode that ends by 10 s.
    assert MecanumTrackEnv(duration=10.0).disturbance is None


@pytest.mark.parametrize(
    "text, expected",
    [
        ("0.2", Disturbance(0.2)),
        ("0.2,5", Disturbance(0.2, time_s=5.0)),
        ("0.2,5,0,1,jump", Disturbance(0.2, time_s=5.0, direction=(0.0, 1.0), mode="jump")),
        ("0.2,pure", Disturbance(0.2, pure_translation=True)),
        ("none", None),
    ],
)
def test_parse_disturbance_strings(text, expected):
    assert parse_disturbance(text) == expected


def test_parse_disturbance_names_the_keywords():
    with pytest.raises(ConfigError, match="',jump'"):
        parse_disturbance("0.2,shove")


def test_saved_state_mid_pulse_continues_bit_identically():
    """A push in progress is part of the env's saved state (an immutable snapshot), like the rest."""
    kwargs = dict(
        disturbance={"displacement_m": 0.3, "time_s": 1.0, "direction": (0, 1)}, duration=1.5, control_period=0.1
    )
    env = MecanumTrackEnv(**kwargs)
    env.reset(seed=0)
    for _ in range(11):  # 1.1 s: 0.1 s into the 0.3 s pulse
        env.step(np.ones(4))
    saved = env.get_state()
    first = [env.step(np.ones(4))[4]["pose"] for _ in range(4)]
    other = MecanumTrackEnv(**kwargs)
    other.reset(seed=0)
    other.set_state(saved)
    again = [other.step(np.ones(4))[4]["pose"] for _ in range(4)]
    env.set_state(saved)
    once_more = [env.step(np.ones(4))[4]["pose"] for _ in range(4)]
    assert np.array_equal(first, again) and np.array_equal(first, once_more)


def test_a_pushed_env_is_freed_with_its_model():
    """The push's scratch data must not keep a finished env's model (~20 MB with its data) alive."""
    import gc
    import weakref

    from mecanum_sim.task.env import MecanumTrackEnv

    env = MecanumTrackEnv(
        backend="mujoco", duration=1.0, disturbance={"time_s": 0.2, "displacement_m": 0.05}, randomization="none"
    )
    env.reset()
    pushes = [env.step(np.zeros(4))[4].get("push") for _ in range(env.n_steps)]
    assert any(p is not None for p in pushes)
    model = weakref.ref(env.model)
    del env
    gc.collect()
    assert model() is None
