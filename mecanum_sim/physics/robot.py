"""What a controller and the task need to know about a robot, read from its compiled model.

:class:`RobotSpec` is derived from an ``MjModel`` and nothing else: the wheels
(their number, names and order), the 3 x n wheel-to-body matrix of the paper's
Eq. 8 (from the roller hulls, see :func:`mecanum_sim.physics.model.kinematics_from_model`),
the wheel-speed limits (the actuators' ``ctrlrange``) and the physics timestep.
Controllers are handed its plain arrays and values, never the spec itself, so
``controllers`` stays free of any ``mecanum_sim`` import.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from mecanum_sim.physics.kinematics import ChassisKinematics
from mecanum_sim.physics.model import ChassisIndex, ModelGeometry, kinematics_from_model

__all__ = ["RobotSpec", "ChassisState", "read_state"]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class RobotSpec:
    """A wheeled omni-directional chassis as read off its model.

    Attributes:
        name: The model's name.
        wheel_names: Wheel actuator names, in command order.
        wheel_to_body: Body twist = ``wheel_to_body @ u`` [m/s, m/s, rad/s per rad/s], shape (3, n_wheels).
        wheel_speed_low, wheel_speed_high: Actuator command limits [rad/s], shape (n_wheels,).
        timestep_s: Physics timestep [s].
        kinematics: The paper's J1, J2 of this chassis.
        geometry: Wheel positions, axles, roller axes and hull radii the kinematics came from.
        index: Addresses of the chassis and wheels in the model.
    """

    name: str
    wheel_names: tuple[str, ...]
    wheel_to_body: np.ndarray
    wheel_speed_low: np.ndarray
    wheel_speed_high: np.ndarray
    timestep_s: float
    kinematics: ChassisKinematics
    geometry: ModelGeometry
    index: ChassisIndex

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> RobotSpec:
        """Derive the spec of the chassis in ``model`` (raises ``ModelError`` if it is not one)."""
        return cls.from_derived(model, *kinematics_from_model(model))

    @classmethod
    def from_derived(cls, model: mujoco.MjModel, kinematics: ChassisKinematics, geometry: ModelGeometry) -> RobotSpec:
        """The spec of ``model`` from kinematics already derived from it (e.g. by ``mecanum_sim.physics.model_cache``)."""
        index = ChassisIndex(model)
        return cls(
            name=model.names[: model.names.index(b"\0")].decode() if model.names else "",
            wheel_names=index.wheel_names,
            wheel_to_body=_frozen(kinematics.body_from_wheel),
            wheel_speed_low=_frozen(index.ctrl_range[:, 0]),
            wheel_speed_high=_frozen(index.ctrl_range[:, 1]),
            timestep_s=float(model.opt.timestep),
            kinematics=kinematics,
            geometry=geometry,
            index=index,
        )

    @property
    def n_wheels(self) -> int:
        """Number of driven wheels."""
        return len(self.wheel_names)

    @property
    def wheel_speed_max(self) -> float:
        """The largest speed every wheel can be commanded in both directions [rad/s] (for symmetric bounds)."""
        return float(min(np.min(-self.wheel_speed_low), np.min(self.wheel_speed_high)))


@dataclass(frozen=True)
class ChassisState:
    """Planar state of the chassis read from MjData.

    Attributes:
        pose: ``[x, y, phi]`` of P in the world [m, m, rad].
        twist: Body twist ``[vx, vy, omega]`` in the chassis frame [m/s, m/s, rad/s].
        wheel_speeds: Measured wheel speeds [rad/s], shape (n_wheels,).
        height: Height of P above the world origin [m].
        up: z component of the chassis z axis (1 when level) [-].
    """

    pose: np.ndarray
    twist: np.ndarray
    wheel_speeds: np.ndarray
    height: float
    up: float


def read_state(index: ChassisIndex, data: mujoco.MjData) -> ChassisState:
    """Pose, body twist and wheel speeds from the free joint and wheel hinges."""
    qw, qx, qy, qz = data.qpos[index.qpos + 3 : index.qpos + 7]
    phi = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    R = data.xmat[index.body].reshape(3, 3)
    # Free-joint velocity: linear part in the world frame, angular part in the body frame.
    v_body = R.T @ data.qvel[index.qvel : index.qvel + 3]
    omega_z = data.qvel[index.qvel + 5]
    return ChassisState(
        pose=np.array([data.qpos[index.qpos], data.qpos[index.qpos + 1], phi]),
        twist=np.array([v_body[0], v_body[1], omega_z]),
        wheel_speeds=data.qvel[index.wheel_dofs].copy(),
        height=float(data.qpos[index.qpos + 2]),
        up=float(R[2, 2]),
    )
