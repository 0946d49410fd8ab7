"""Every extension point takes a new entry without touching existing modules: a robot from
another MJCF file, a physics backend, a reference path (docs/ARCHITECTURE.md shows each)."""

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from controllers import MPCConfig, MPCController
from mecanum_sim.physics.backends import PhysicsBackend, PlanarState, StepOutcome, substeps_per_period
from mecanum_sim.physics.kinematics import ChassisKinematics, default_chassis_table
from mecanum_sim.physics.model import model_dir
from mecanum_sim.physics.robot import RobotSpec
from mecanum_sim.registry import BACKENDS, PATHS
from mecanum_sim.runs.runner import run_episode
from mecanum_sim.task.env import MecanumTrackEnv
from mecanum_sim.task.paths import Path as RefPath


def _scaled_chassis(folder: Path, scale: float, rollers: int) -> Path:
    """The shipped chassis with wheel positions scaled by ``scale`` and ``rollers`` rollers per wheel."""
    xml = (model_dir() / "mecanum.xml").read_text()
    xml = re.sub(
        r'<replicate count="\d+" euler="0 [\d.]+ 0"', f'<replicate count="{rollers}" euler="0 {360 / rollers:g} 0"', xml
    )

    def scale_pos(m: re.Match) -> str:
        x, y = float(m.group(2)) * scale, float(m.group(3)) * scale
        return f'<body name="{m.group(1)}" pos="{x:.6f} {y:.6f} 0"'

    xml = re.sub(r'<body name="(wheel_\w+)" pos="(\S+) (\S+) 0"', scale_pos, xml)
    (folder / "mecanum.xml").write_text(xml)
    scene = folder / "scene.xml"
    scene.write_text((model_dir() / "scene.xml").read_text())
    return scene


def test_robot_from_another_mjcf_file(tmp_path):
    scene = _scaled_chassis(tmp_path, scale=1.25, rollers=12)
    env = MecanumTrackEnv(xml_file=str(scene), backend="mujoco", disturbance=None, duration=4.0)
    robot = env.robot
    assert robot.n_wheels == 4
    # The kinematics follow the edited file: l scales, the hull radius is re-derived.
    l = np.linalg.norm(robot.geometry.positions, axis=1)
    assert np.allclose(l, 1.25 * 0.291, atol=1e-4)
    table = ChassisKinematics.from_table(
        default_chassis_table(l=1.25 * 0.291, r=float(robot.geometry.rolling_radius.mean()))
    )
    assert np.allclose(robot.wheel_to_body, table.body_from_wheel, atol=1e-3)
    controller = MPCController(robot.wheel_to_body, MPCConfig(control_period_s=env.control_period))
    result = run_episode(env, controller, seed=0)
    assert result.termination_reason == "duration"
    assert result.dl[-1] < 0.5 * result.dl[0]  # it drives towards the path


class FrozenBackend:
    """A toy backend: the chassis never moves (a stand-in for a new simulator)."""

    name = "frozen"

    def __init__(self, model: mujoco.MjModel, robot: RobotSpec, control_period_s: float) -> None:
        self.model, self.data, self.robot = model, mujoco.MjData(model), robot
        self.n_sub = substeps_per_period(control_period_s, robot.timestep_s)
        self.state = PlanarState.at_rest(np.zeros(3), robot.n_wheels)

    def configure(self, physics):
        pass

    def reset(self, pose):
        self.state = PlanarState.at_rest(pose, self.robot.n_wheels)

    def step(self, command, events=(), observer=None):
        return StepOutcome()

    def body_poses(self):
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.xpos.copy(), self.data.xquat.copy()

    def get_state(self):
        return self.state

    def set_state(self, state):
        self.state = state


@pytest.fixture
def frozen_backend():
    BACKENDS.register("frozen", FrozenBackend, "toy: the chassis never moves")
    yield
    BACKENDS.unregister("frozen")


def test_new_backend_is_a_registry_entry(frozen_backend):
    assert isinstance(FrozenBackend(*_args()), PhysicsBackend)
    env = MecanumTrackEnv(backend="frozen", disturbance=None, duration=2.0, randomization="none")
    obs, info = env.reset()
    for _ in range(env.n_steps):
        obs, _, terminated, truncated, info = env.step(np.full(4, 5.0))
    assert truncated and np.array_equal(info["pose"], [0.0, 0.0, 0.0])


def _args():
    from mecanum_sim.physics.model import load_model

    model = load_model()
    return model, RobotSpec.from_model(model), 0.5


@pytest.fixture
def line_path():
    def line() -> RefPath:
        return RefPath.from_callable(lambda t: [0.0, 0.1 * t, 0.0], name="line")

    PATHS.register("toy_line", line, "toy: strafe along +y at 0.1 m/s")
    yield
    PATHS.unregister("toy_line")


def test_new_path_is_a_registry_entry(line_path):
    env = MecanumTrackEnv(path="toy_line", backend="kinematic", disturbance=None, duration=3.0)
    assert env.path.name == "line"
    assert np.allclose(env.reference_samples()[-1], [0.0, 0.3, 0.0])


def test_an_edited_model_file_is_compiled_again(tmp_path):
    import os
    import time

    scene = _scaled_chassis(tmp_path, scale=1.0, rollers=10)
    first = MecanumTrackEnv(xml_file=str(scene), backend="kinematic").robot.wheel_to_body.copy()
    _scaled_chassis(tmp_path, scale=1.5, rollers=10)
    later = time.time_ns() + 10_000_000
    os.utime(tmp_path / "mecanum.xml", ns=(later, later))
    second = MecanumTrackEnv(xml_file=str(scene), backend="kinematic").robot.wheel_to_body
    assert not np.allclose(first, second)
