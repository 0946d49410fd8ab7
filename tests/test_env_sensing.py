"""The env with simulated sensing: seeds, the observation from the estimate, bad parameters, delay, action space."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from mecanum_sim.errors import ConfigError, ModelError
from mecanum_sim.physics.kinematics import integrate_pose
from mecanum_sim.sensing import Measurements, SensorSpec
from mecanum_sim.task.env import MecanumTrackEnv

ACTIONS = np.random.default_rng(5).uniform(-3.0, 3.0, size=(6, 4))


def episode(env, seed=0, actions=ACTIONS):
    obs, info = env.reset(seed=seed)
    out = [(obs, info)]
    for a in actions:
        obs, _, _, _, info = env.step(a)
        out.append((obs, info))
    return out


def test_same_seed_is_bit_identical_with_the_ekf():
    make = lambda: MecanumTrackEnv(feedback="ekf", duration=3.0, disturbance=None)  # noqa: E731
    a, b = episode(make()), episode(make())
    again = episode(make(), seed=1)
    for (oa, ia), (ob, ib) in zip(a, b):
        assert np.array_equal(oa, ob) and np.array_equal(ia["estimate"], ib["estimate"])
        assert np.array_equal(ia["estimate_cov"], ib["estimate_cov"])
    assert not np.array_equal(a[-1][1]["estimate"], again[-1][1]["estimate"])


def test_the_observation_is_built_from_the_estimate_and_reward_from_the_truth():
    env = MecanumTrackEnv(feedback="odometry", duration=3.0, disturbance=None)
    env.reset(seed=0)
    for a in ACTIONS:
        obs, reward, _, _, info = env.step(a)
        twist, wheels = env.perception.observed_motion(env.physics.state)
        assert np.array_equal(obs, env.reference.observation(env._k, info["estimate"], twist, wheels))
        assert reward == info["reward_distance"] + info["reward_heading"]
        truth_terms = env.reward.terms(info["dl"] / 100.0, info["dphi"] / 100.0)
        assert info["reward_distance"] == pytest.approx(truth_terms["reward_distance"], rel=1e-12)
    truth = env.reference.observation(env._k, info["pose"], info["body_twist"], info["wheel_speeds"])
    assert not np.allclose(obs, truth, atol=1e-4)  # slip: the estimate is not the truth
    assert np.max(np.abs(info["estimate_error"])) > 1e-4
    assert info["dl"] == pytest.approx(100.0 * np.hypot(*(info["reference"][:2] - info["pose"][:2])))
    assert info["belief_dl"] == pytest.approx(100.0 * np.hypot(*(info["reference"][:2] - info["estimate"][:2])))
    assert isinstance(info["measurements"], Measurements) and info["measurements"].encoder_counts.dtype == np.int64


def test_truth_feedback_is_today_s_env():
    env = MecanumTrackEnv(duration=2.0, disturbance=None)
    env.reset(seed=0)
    for a in ACTIONS[:4]:
        obs, _, _, _, info = env.step(a)
        assert np.array_equal(info["estimate"], info["pose"]) and not np.any(info["estimate_cov"])
        assert info["belief_dl"] == info["dl"] and "measurements" not in info
        expected = env.reference.observation(env._k, info["pose"], info["body_twist"], info["wheel_speeds"])
        assert np.array_equal(obs, expected)


def test_simulating_the_sensors_leaves_the_physics_unchanged():
    truth = episode(MecanumTrackEnv(duration=3.0, disturbance=None))
    ekf = episode(MecanumTrackEnv(duration=3.0, disturbance=None, feedback="ekf"))
    assert all(np.array_equal(a[1]["pose"], b[1]["pose"]) for a, b in zip(truth, ekf))


@pytest.mark.parametrize("backend", ["mujoco", "kinematic"])
def test_the_stream_ends_at_the_period_s_true_state(backend):
    env = MecanumTrackEnv(backend=backend, feedback="odometry", duration=1.0, disturbance=None)
    env.reset(seed=0)
    outcome = env.physics.step(np.array([3.0, -2.0, 3.0, -2.0]))
    s, state = outcome.samples, env.physics.state
    assert s.t.shape == (env.physics.n_sub,) and s.t[0] == pytest.approx(env.robot.timestep_s)
    assert np.array_equal(s.wheel_angle[-1], state.wheel_angles)
    assert np.allclose(s.pose[-1], state.pose, atol=1e-12)
    if backend == "mujoco":  # sensordata after mj_step lags by a step: the stream must not
        qvel = env.data.qvel[env.robot.index.qvel + 3 : env.robot.index.qvel + 6]
        assert np.allclose(s.gyro[-1], qvel, rtol=1e-12, atol=1e-15)
        mujoco.mj_forward(env.model, env.data)
        assert np.array_equal(s.accel[-1], env.data.sensor("imu_accel").data)
    else:
        assert s.accel[-1, 2] == pytest.approx(9.81) and s.gyro[-1, 2] == pytest.approx(state.twist[2])


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"feedback": "gps"}, r"unknown feedback 'gps'; valid: truth, odometry, odometry_gyro, ekf"),
        ({"feedback": "ekf", "sensors": {"gyro_noise_density": -1.0}}, r"gyro_noise_density = -1.0 .* >= 0"),
        ({"feedback": "ekf", "sensors": {"fix_rate_hz": 300.0}}, r"fix_rate_hz = 300.0 .* integer multiple"),
        ({"feedback": "ekf", "sensors": {"fix_latency_s": 5.0}}, r"fix_latency_s = 5.0 .* the episode length 2.0 s"),
        ({"feedback": "ekf", "sensors": {"lidar": 1}}, r"unknown SensorSpec keys lidar"),
        ({"sensors": {"fix_rate_hz": 5.0}}, r"sensors have no effect with feedback='truth'"),
        ({"actuation_delay": 0.003}, r"actuation_delay = 0.003 s is invalid; valid: 0 to 0.1 s, a multiple"),
        ({"actuation_delay": 0.2}, r"valid: 0 to 0.1 s"),
        ({"actuation_delay": -0.002}, r"valid: 0 to 0.1 s"),
        ({"action_space": "box"}, r"unknown action_space 'box'; valid: wheel_speed, normalized"),
    ],
)
def test_bad_sensing_parameters_are_one_line_errors(kwargs, message):
    with pytest.raises(ConfigError, match=message) as err:
        MecanumTrackEnv(duration=2.0, **kwargs)
    assert "\n" not in str(err.value)


def test_a_sensor_file_is_read_and_a_bad_one_named(tmp_path):
    good = tmp_path / "sensors.json"
    good.write_text(json.dumps({"fix_sigma_xy_m": 0.05, "fix_rate_hz": 5.0}))
    env = MecanumTrackEnv(feedback="ekf", sensors=str(good), duration=2.0)
    assert env.sensors == SensorSpec(fix_sigma_xy_m=0.05, fix_rate_hz=5.0)
    (tmp_path / "bad.json").write_text("{")
    for name, message in (("bad.json", "is not JSON"), ("missing.json", "cannot read the sensor file")):
        with pytest.raises(ConfigError, match=message):
            MecanumTrackEnv(feedback="ekf", sensors=str(tmp_path / name), duration=2.0)


def test_nothing_falls_back_to_truth_silently(tmp_path):
    from mecanum_sim.physics.model import model_dir

    xml = (model_dir() / "mecanum.xml").read_text()
    start, end = xml.index("<sensor>"), xml.index("</sensor>") + len("</sensor>")
    (tmp_path / "mecanum.xml").write_text(xml[:start] + xml[end:])
    (tmp_path / "scene.xml").write_text((model_dir() / "scene.xml").read_text())
    MecanumTrackEnv(xml_file=str(tmp_path / "scene.xml"), duration=2.0)  # truth needs no sensor
    for backend in ("mujoco", "kinematic"):
        with pytest.raises(ModelError, match="lacks the sensors jointpos on wheel hinge wheel_fl"):
            MecanumTrackEnv(xml_file=str(tmp_path / "scene.xml"), backend=backend, feedback="ekf", duration=2.0)
    env = MecanumTrackEnv(feedback="odometry_gyro", duration=2.0, disturbance=None)
    _, info = episode(env, actions=ACTIONS[:2])[-1]
    assert not np.array_equal(info["estimate"], info["pose"]) and np.all(np.diag(info["estimate_cov"]) > 0)


def test_the_actuation_delay_holds_the_old_command_on_both_backends():
    cmd = np.array([2.0, -1.0, 2.0, -1.0])
    env = MecanumTrackEnv(backend="kinematic", actuation_delay=0.1, duration=2.0, randomization="none")
    env.reset(seed=0)
    _, _, _, _, info = env.step(cmd)
    expected = integrate_pose(env.path.start_pose, env.wheel_to_body @ cmd, 0.4)  # 0.1 s at rest, then cmd
    assert np.allclose(info["pose"], expected, atol=1e-12)
    assert np.allclose(info["wheel_speeds"], 0.8 * cmd)
    mujoco_env = MecanumTrackEnv(actuation_delay=0.1, feedback="ekf", duration=2.0, randomization="none")
    prompt = MecanumTrackEnv(duration=2.0, randomization="none")
    for e in (mujoco_env, prompt):
        e.reset(seed=0)
        e.step(cmd)
    assert np.all(np.abs(mujoco_env.physics.state.wheel_angles) < np.abs(prompt.physics.state.wheel_angles))


def test_get_state_continues_bit_identically_with_the_ekf():
    env = MecanumTrackEnv(feedback="ekf", actuation_delay=0.05, duration=3.0, disturbance=None)
    env.reset(seed=2)
    env.step(ACTIONS[0])
    snapshot = env.get_state()
    first = [env.step(a)[4]["estimate"] for a in ACTIONS[1:4]]
    env.set_state(snapshot)
    assert all(np.array_equal(a, env.step(b)[4]["estimate"]) for a, b in zip(first, ACTIONS[1:4]))


def test_the_normalized_action_space_maps_onto_the_ctrlrange():
    env = MecanumTrackEnv(action_space="normalized", duration=2.0, backend="kinematic")
    assert env.action_space.low.min() == -1.0 and env.action_space.high.max() == 1.0
    env.reset(seed=0)
    assert np.array_equal(env.check_action(np.ones(4)), env.ctrl_high)
    assert np.array_equal(env.check_action(-np.ones(4)), env.ctrl_low)
    assert np.array_equal(env.check_action(np.full(4, 3.0)), env.ctrl_high)  # clipped to the space first
    u = np.array([1.0, -2.0, 3.5, 0.0])
    assert np.allclose(env.check_action(env.action_of_command(u)), u)


def test_numpy_scalars_are_accepted_as_numbers():
    env = MecanumTrackEnv(
        backend="kinematic",
        duration=np.float64(2.0),
        control_period=np.float32(0.5),
        actuation_delay=np.float64(0.01),
        max_distance_error=np.float32(1.5),
        preview_steps=np.int64(3),
        randomization={"start_position_m": np.float32(0.01), "floor_friction": (np.float32(0.5), np.float64(0.8))},
    )
    assert env.n_steps == 4 and env.preview_steps == 3
    env.reset(seed=np.int64(3))


def test_a_duration_that_is_not_a_whole_number_of_periods_says_so():
    with pytest.warns(UserWarning, match=r"duration 1.3 s is not a multiple of the control period 0.5 s: .* 2 periods"):
        env = MecanumTrackEnv(backend="kinematic", duration=1.3)
    assert env.n_steps == 2
