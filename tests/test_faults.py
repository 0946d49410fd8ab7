"""Physics faults end the episode with a named reason; an unphysical floor friction is refused."""

import mujoco
import numpy as np
import pytest

from mecanum_sim.errors import ConfigError, ModelError
from mecanum_sim.physics.backends.faults import FAULT_KINDS, FaultMonitor
from mecanum_sim.physics.model import FLOOR_FRICTION_RANGE, load_model
from mecanum_sim.physics.robot import RobotSpec
from mecanum_sim.task.env import MecanumTrackEnv


@pytest.fixture(scope="module")
def setup():
    model = load_model()
    return model, RobotSpec.from_model(model)


def _started(model, robot):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    monitor = FaultMonitor(model, robot)
    monitor.start(data)
    return data, monitor


INJECTIONS = {
    "mujoco_warning": lambda d, r: setattr(d.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)], "number", 1),
    "non_finite": lambda d, r: d.qvel.__setitem__(r.index.qvel, np.nan),
    "below_floor": lambda d, r: d.qpos.__setitem__(r.index.qpos + 2, d.qpos[r.index.qpos + 2] - 0.03),
    "airborne": lambda d, r: d.qpos.__setitem__(r.index.qpos + 2, d.qpos[r.index.qpos + 2] + 0.2),
    "tilted": lambda d, r: d.qpos.__setitem__(
        slice(r.index.qpos + 3, r.index.qpos + 7), [np.cos(0.2), np.sin(0.2), 0.0, 0.0]
    ),
    "overspeed": lambda d, r: d.qvel.__setitem__(r.index.qvel, 15.0),
}


def test_every_fault_kind_has_an_injection():
    assert set(INJECTIONS) == set(FAULT_KINDS)


@pytest.mark.parametrize("kind", FAULT_KINDS)
def test_injected_fault_is_named(setup, kind):
    model, robot = setup
    data, monitor = _started(model, robot)
    assert monitor.check(data) is None
    INJECTIONS[kind](data, robot)
    fault = monitor.check(data)
    assert fault is not None and fault.kind == kind and fault.detail


def test_wheel_spin_beyond_physical_bound_is_overspeed(setup):
    model, robot = setup
    data, monitor = _started(model, robot)
    data.qvel[robot.index.wheel_dofs[2]] = 11.0 * robot.wheel_speed_max
    assert monitor.check(data).kind == "overspeed"


#: Injections physics cannot undo within one control period (contacts lift a chassis 3 cm
#: below the floor back up within 0.5 s, so the env-level test drops it through the floor).
PERSISTENT = {
    **INJECTIONS,
    "below_floor": lambda d, r: d.qpos.__setitem__(r.index.qpos + 2, -1.0),
    "airborne": lambda d, r: d.qpos.__setitem__(r.index.qpos + 2, 3.0),
}


@pytest.mark.parametrize("kind", FAULT_KINDS)
def test_fault_ends_env_episode(kind):
    env = MecanumTrackEnv(disturbance=None, duration=3.0)
    env.reset(seed=0)
    PERSISTENT[kind](env.data, env.robot)
    # Physics may turn the injected state into another fault (MuJoCo resets NaN states with a warning),
    # but the episode must end on the first step with a named physics fault.
    _, _, terminated, truncated, info = env.step(np.zeros(env.robot.n_wheels))
    assert terminated and not truncated
    reason = info["termination_reason"]
    assert reason.startswith("physics_fault: ") and reason.removeprefix("physics_fault: ") in FAULT_KINDS
    assert info["fault"]
    with pytest.raises(RuntimeError):
        env.step(np.zeros(env.robot.n_wheels))


def test_clean_random_episode_has_no_fault():
    env = MecanumTrackEnv(disturbance=None, duration=5.0, max_distance_error=None)
    env.reset(seed=0)
    rng = np.random.default_rng(3)
    for _ in range(env.n_steps):
        _, _, terminated, truncated, info = env.step(rng.uniform(env.ctrl_low, env.ctrl_high))
        assert not terminated
    assert info["termination_reason"] == "duration"


@pytest.mark.parametrize("friction", [0.0, 0.005, 2.5, 10.0, 100.0, float("nan"), "1.0", True])
def test_unphysical_floor_friction_is_refused(friction):
    with pytest.raises(ModelError, match=r"floor_friction must be .* in \[0.01, 2.0\]"):
        load_model(floor_friction=friction)


@pytest.mark.parametrize("friction", FLOOR_FRICTION_RANGE)
def test_floor_friction_range_ends_are_valid_and_stay_on_the_floor(friction):
    env = MecanumTrackEnv(floor_friction=friction, disturbance=None, duration=3.0, max_distance_error=None)
    env.reset(seed=0)
    for _ in range(env.n_steps):
        _, _, terminated, _, info = env.step(np.full(env.robot.n_wheels, 3.0))
        assert not terminated, info.get("fault")


def test_a_lift_off_inside_a_control_period_is_caught():
    """The chassis hops and lands within one period: the end state looks fine, a physics step does not."""
    env = MecanumTrackEnv(disturbance=None, duration=3.0, randomization="none")
    env.reset(seed=0)
    env.data.qvel[env.robot.index.qvel + 2] = 1.0  # up at 1 m/s: about 5 cm high, back within 0.5 s
    _, _, terminated, _, info = env.step(np.zeros(env.robot.n_wheels))
    assert env.physics.faults.check(env.data) is None  # the period's last state is on the floor again
    assert terminated and info["termination_reason"] == "physics_fault: airborne"
    t = float(info["fault"].split("at t = ")[1].split(" s")[0])
    assert 0.0 < t < 0.1


def test_every_step_of_a_period_is_checked(setup):
    model, robot = setup
    data, monitor = _started(model, robot)
    qpos, qvel = np.tile(data.qpos, (250, 1)), np.tile(data.qvel, (250, 1))
    t = 0.002 * np.arange(1, 251)
    assert monitor.check_steps(data, qpos, qvel, t) is None
    qpos[137, robot.index.qpos + 2] += 0.012  # every wheel 12 mm up at one step
    fault = monitor.check_steps(data, qpos, qvel, t)
    assert fault.kind == "airborne" and "t = 0.276 s" in fault.detail
    qpos[137, robot.index.qpos + 2] -= 0.012
    qvel[3, robot.index.qvel + 5] = 40.0
    assert monitor.check_steps(data, qpos, qvel, t).kind == "overspeed"


@pytest.mark.parametrize(
    "kwargs",
    [
        {"disturbance": 1.5},
        {"disturbance": {"displacement_m": 0.1, "pulse_s": 0.02}},
        {"disturbance": None, "randomization": {"push_magnitude_m": (0.5, 1.0), "push_time_s": (5.0, 20.0)}},
    ],
)
def test_an_unrealisable_push_is_refused_at_construction(kwargs):
    if "randomization" in kwargs:  # a drawn pulse of up to 1 m is realisable in 0.3 s, not in 0.1 s
        MecanumTrackEnv(**kwargs)
        kwargs = {**kwargs, "disturbance": {"displacement_m": 0.2, "pulse_s": 0.1}}
    with pytest.raises(ConfigError, match=r"cannot be realised on this chassis|displacement_m must be in \(0, "):
        MecanumTrackEnv(**kwargs)
