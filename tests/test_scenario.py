"""The seed draws the scenario: same seed, bit-identical episode; different seeds, different episodes."""

import numpy as np
import pytest

from mecanum_sim.errors import ConfigError
from mecanum_sim.task.env import MecanumTrackEnv
from mecanum_sim.task.scenario import Randomization

WIDE = {
    "push_magnitude_m": (0.1, 0.3),
    "push_direction_rad": (-3.0, 3.0),
    "push_time_s": (2.0, 3.0),
    "floor_friction": (0.4, 1.2),
    "payload_kg": (0.0, 10.0),
    "com_offset_m": 0.05,
    "wheel_speed_limit_scale": (0.8, 1.0),
}


def _episode(env, seed):
    _, info = env.reset(seed=seed)
    poses = [info["pose"]]
    for k in range(env.n_steps):
        _, _, term, trunc, info = env.step(np.full(4, 3.0) * (1 if k % 2 else -1))
        poses.append(info["pose"])
        if term or trunc:
            break
    return env.scenario, np.array(poses)


@pytest.mark.parametrize("backend", ["mujoco", "kinematic"])
def test_same_seed_same_episode_different_seed_different_episode(backend):
    env = MecanumTrackEnv(backend=backend, duration=4.0, disturbance=None, randomization=WIDE, max_distance_error=None)
    s1, a = _episode(env, 1)
    s1b, b = _episode(env, 1)
    s2, c = _episode(env, 2)
    assert s1 == s1b and np.array_equal(a, b)
    assert s1 != s2 and not np.array_equal(a, c)
    assert s1.disturbance is not None and 0.1 <= s1.disturbance.displacement_m <= 0.3


def test_default_start_noise_is_small_and_seeded():
    env = MecanumTrackEnv(backend="kinematic")
    nominal = np.array(env.path.start_pose)
    draws = np.array([env.reset(seed=s)[1]["scenario"]["initial_pose"] for s in range(20)])
    offsets = draws - nominal
    assert np.all(np.abs(offsets[:, :2]) <= 0.002) and np.all(np.abs(offsets[:, 2]) <= 0.002)
    assert len({tuple(r) for r in draws}) == 20


def test_none_reproduces_the_paper_start_for_every_seed():
    env = MecanumTrackEnv(backend="kinematic", randomization="none")
    for seed in (0, 1, 99):
        assert env.reset(seed=seed)[1]["scenario"]["initial_pose"] == (0.0, 0.0, 0.0)


def test_drawn_physics_reaches_the_model():
    env = MecanumTrackEnv(
        disturbance=None, duration=1.0, randomization={"floor_friction": (0.5, 0.6), "payload_kg": (5.0, 6.0)}
    )
    env.reset(seed=3)
    floor = env.model.geom("floor").id
    assert env.model.geom_friction[floor, 0] == pytest.approx(env.scenario.floor_friction)
    assert 0.5 <= env.scenario.floor_friction <= 0.6
    env2 = MecanumTrackEnv(disturbance=None, duration=1.0, randomization="none")
    body = env.robot.index.body
    assert env.model.body_mass[body] == pytest.approx(env2.model.body_mass[body] + env.scenario.payload_kg)


@pytest.mark.parametrize(
    "spec, fragment",
    [
        ({"push_magnitud_m": (0.1, 0.2)}, "unknown randomization field"),
        ({"floor_friction": (0.5, 5.0)}, "floor_friction must satisfy"),
        ({"payload_kg": (3.0, 1.0)}, "payload_kg must satisfy"),
        ({"start_position_m": -1.0}, "start_position_m must be a number"),
        ("some", "randomization must be"),
    ],
)
def test_bad_randomization_is_refused(spec, fragment):
    with pytest.raises(ConfigError, match=fragment):
        MecanumTrackEnv(backend="kinematic", randomization=spec)


def test_push_time_range_must_lie_in_the_episode():
    with pytest.raises(ConfigError, match="reaches past"):
        MecanumTrackEnv(backend="kinematic", duration=5.0, randomization=Randomization(push_time_s=(3.0, 6.0)))


@pytest.mark.parametrize("variant, nominal", [("default", 1.0), ("low_friction", 0.3)])
def test_physical_randomization_samples_physics_around_the_model(variant, nominal):
    env = MecanumTrackEnv(variant=variant, duration=1.0, randomization="physical")  # the paper push at 10 s is cut
    scenarios = [env.reset(seed=s)[1]["scenario"] for s in range(12)]
    friction = np.array([s["floor_friction"] for s in scenarios])
    assert np.all((0.75 * nominal <= friction) & (friction <= 1.25 * nominal)) and np.ptp(friction) > 0.1 * nominal
    payload = np.array([s["payload_kg"] for s in scenarios])
    assert np.all((payload >= 0.0) & (payload <= 5.0)) and np.ptp(payload) > 1.0
    assert all(s["disturbance"] is None for s in scenarios)  # no push to turn: none is added
    assert env.model.geom_friction[env.physics._floor, 0] == friction[-1]


def test_physical_randomization_turns_the_push_and_records_the_sensor_noise():
    env = MecanumTrackEnv(duration=12.0, randomization="physical", feedback="ekf")
    pushes, bias = [], []
    for seed in range(6):
        drawn = env.reset(seed=seed)[1]["scenario"]
        pushes.append(env.scenario.disturbance)
        bias.append(drawn["gyro_bias_rad_s"])
    assert len({p.direction for p in pushes}) == 6 and {p.displacement_m for p in pushes} == {0.2}
    assert len(set(bias)) == 6 and max(map(abs, bias)) < 5 * env.sensors.gyro_bias_sigma


def test_the_default_mode_still_draws_only_the_start_noise():
    env = MecanumTrackEnv(backend="kinematic")
    scenario = env.reset(seed=7)[1]["scenario"]
    noise = np.random.default_rng(7).uniform(-1.0, 1.0, size=3) * 0.002  # Gymnasium seeds PCG64(seed)
    assert scenario["initial_pose"] == tuple(float(v) for v in np.asarray(env.path.start_pose) + noise)
    assert scenario["floor_friction"] is None and scenario["payload_kg"] == 0.0


def test_randomization_numbers_must_be_numbers():
    with pytest.raises(ConfigError, match=r"floor_friction must be a \(low, high\) pair of numbers"):
        Randomization(floor_friction=("0.5", 0.8))
    with pytest.raises(ConfigError, match=r"start_position_m must be a number"):
        Randomization(start_position_m=True)
