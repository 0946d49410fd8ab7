"""What a controller and the task need to know about a robot, read from its compiled model.

:class:`RobotSpec` is derived from an ``MjModel`` and nothing else: the wheels
(their number, names and order), the 3 x n wheel-to-body matrix of the paper's
Eq. 8 (from the roller hulls, see :func:`mecanum_sim.physics.model.kinematics_from_model`),
the wheel-speed limits (the actuators' ``ctrlrange``) and the physics timestep.
Controllers are handed its plain arrays and values, never the spec itself, so
``controllers`` stays free of any ``mecanum_sim`` import. :class:`SensorIndex`
finds the chassis' sensors in ``data.sensordata``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from mecanum_sim.errors import ModelError
from mecanum_sim.physics.kinematics import ChassisKinematics, wrap_angle
from mecanum_sim.physics.model import ChassisIndex, ModelGeometry, kinematics_from_model
from mecanum_sim.physics.samples import RawStream

__all__ = ["RobotSpec", "ChassisState", "SensorIndex", "read_state"]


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
        """The spec of ``model`` from kinematics already derived from it (``mecanum_sim.physics.model_cache``)."""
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


def _quat_matrix(quat: np.ndarray) -> np.ndarray:
    m = np.empty(9)
    mujoco.mju_quat2Mat(m, np.asarray(quat, dtype=float))
    return m.reshape(3, 3)


@dataclass(frozen=True)
class SensorIndex:
    """Where the chassis' sensors sit in ``data.sensordata``, found by type and attachment.

    The model declares a ``jointpos`` on every wheel hinge (encoders), a ``gyro`` and an
    ``accelerometer`` at one site of the chassis (the IMU; its axes may be rotated against the chassis'),
    and a ``framepos`` and ``framequat`` of a site at the chassis origin P (ground truth).

    Attributes:
        columns: sensordata addresses: W wheel angles, gyro (3), accelerometer (3), position (3), quaternion (4).
        n_wheels: W.
        imu_rotation: IMU site axes in the chassis frame, (3, 3).
        imu_position: IMU site position in the chassis frame [m], (3,).
    """

    columns: np.ndarray
    n_wheels: int
    imu_rotation: np.ndarray
    imu_position: np.ndarray

    @classmethod
    def from_model(cls, model: mujoco.MjModel, index: ChassisIndex) -> SensorIndex:
        """Find the sensors; ModelError naming the missing ones (models/mecanum.xml shows how to declare them)."""
        types = mujoco.mjtSensor
        site = int(mujoco.mjtObj.mjOBJ_SITE)

        def find(kind, ok) -> int | None:
            hits = [i for i in range(model.nsensor) if model.sensor_type[i] == kind and ok(i)]
            return hits[0] if hits else None

        def chassis_site(i) -> bool:
            return model.sensor_objtype[i] == site and model.site_bodyid[model.sensor_objid[i]] == index.body

        def at_origin(i) -> bool:
            j = model.sensor_objid[i]
            return chassis_site(i) and model.sensor_reftype[i] == 0 and not np.any(model.site_pos[j])

        wheels = [find(types.mjSENS_JOINTPOS, lambda i, j=j: model.sensor_objid[i] == j) for j in index.wheel_joints]
        gyro = find(types.mjSENS_GYRO, chassis_site)
        accel = find(types.mjSENS_ACCELEROMETER, chassis_site)
        pos = find(types.mjSENS_FRAMEPOS, at_origin)
        quat = find(
            types.mjSENS_FRAMEQUAT, lambda i: at_origin(i) and not np.any(model.site_quat[model.sensor_objid[i]][1:])
        )
        named = {f"jointpos on wheel hinge {n}": w for n, w in zip(index.wheel_names, wheels)}
        named.update({"gyro at a chassis site": gyro, "accelerometer at a chassis site": accel})
        named.update({"framepos of a site at the chassis origin": pos, "framequat of that site": quat})
        missing = [name for name, found in named.items() if found is None]
        if missing:
            raise ModelError(
                f"the model lacks the sensors {', '.join(missing)}; declare them as models/mecanum.xml does"
            )
        if model.sensor_objid[gyro] != model.sensor_objid[accel]:
            raise ModelError("the gyro and the accelerometer must sit at the same site (the IMU)")
        adr = [int(model.sensor_adr[i]) for i in (*wheels, gyro, accel, pos, quat)]
        width = [1] * len(wheels) + [3, 3, 3, 4]
        columns = np.concatenate([np.arange(a, a + w) for a, w in zip(adr, width)])
        imu = int(model.sensor_objid[gyro])
        return cls(columns, len(wheels), _quat_matrix(model.site_quat[imu]), model.site_pos[imu].copy())

    def stream(self, t: np.ndarray, rows: np.ndarray, phi0: float) -> RawStream:
        """The :class:`RawStream` of sensordata ``rows`` (n, nsensordata) at times ``t``; phi continues phi0."""
        x = rows[:, self.columns]
        w = self.n_wheels
        qw, qx, qy, qz = x[:, w + 9 :].T
        yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        steps = wrap_angle(np.diff(np.concatenate(([phi0], yaw))))
        pose = np.column_stack((x[:, w + 6], x[:, w + 7], phi0 + np.cumsum(steps)))
        rot = self.imu_rotation.T
        return RawStream(t, x[:, :w], x[:, w : w + 3] @ rot, x[:, w + 3 : w + 6] @ rot, pose)
