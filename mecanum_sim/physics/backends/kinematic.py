"""The paper's ideal chassis: Eq. 8 integrated exactly, no contact, no slip.

This is what the paper's SIMULINK results were made with and the no-slip
reference that slip is measured against. The body twist ``wheel_to_body @ u``
is held over the control period and the pose integrated in closed form
(:func:`~mecanum_sim.physics.kinematics.integrate_pose`); a push is an instantaneous
jump of the pose, as in the paper. The MuJoCo model is only used to place the
bodies for frames and rendering.

Sensor stream (when on): the ideal motion sampled after every physics step: wheel angles from the held
commands, the pose in closed form, the gyro from the twist and the accelerometer from the motion at the
IMU site, ``a = (-omega vy, omega vx, 0) - omega^2 r_xy`` for a constant body twist, minus gravity
(the velocity jumps where a command changes are not sampled).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from mecanum_sim.errors import ConfigError
from mecanum_sim.physics.backends.base import (
    CommandDelay,
    PhysicsParameters,
    PlanarState,
    PushEvent,
    StepOutcome,
    substeps_per_period,
)
from mecanum_sim.physics.disturbance import jump_report
from mecanum_sim.physics.frames import FrameSampler
from mecanum_sim.physics.kinematics import integrate_pose
from mecanum_sim.physics.robot import RobotSpec, SensorIndex
from mecanum_sim.physics.samples import RawStream

__all__ = ["KinematicBackend", "place_chassis"]


def place_chassis(model: mujoco.MjModel, data: mujoco.MjData, robot: RobotSpec, pose: np.ndarray) -> None:
    """Write the planar ``pose`` [m, m, rad] into the chassis' free joint (height and tilt untouched)."""
    q = robot.index.qpos
    data.qpos[q] = pose[0]
    data.qpos[q + 1] = pose[1]
    data.qpos[q + 3 : q + 7] = [np.cos(pose[2] / 2), 0.0, 0.0, np.sin(pose[2] / 2)]


@dataclass(frozen=True)
class _Snapshot:
    backend: str
    n_wheels: int
    period: int
    state: PlanarState
    delay: tuple


def _poses_along(pose: np.ndarray, twist: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Poses (n, 3) after moving from ``pose`` with a constant body twist for each of ``times`` [s] (closed form)."""
    vx, vy, om = (float(v) for v in twist)
    dphi = om * times
    small = np.abs(dphi) < 1e-9
    safe = om if om != 0.0 else 1.0
    a = np.where(small, times * (1.0 - dphi * dphi / 6.0), np.sin(dphi) / safe)
    b = np.where(small, times * dphi / 2.0, (1.0 - np.cos(dphi)) / safe)
    dx, dy = a * vx - b * vy, b * vx + a * vy
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.column_stack((pose[0] + c * dx - s * dy, pose[1] + s * dx + c * dy, pose[2] + dphi))


class KinematicBackend:
    """Exact integration of the no-slip kinematics.

    Args:
        model: The chassis scene (for the matrix and for placing bodies).
        robot: The chassis spec of ``model``.
        control_period_s: Length of one :meth:`step` [s], a multiple of the timestep.
    """

    name = "kinematic"

    def __init__(self, model: mujoco.MjModel, robot: RobotSpec, control_period_s: float) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.robot = robot
        self.control_period_s = float(control_period_s)
        self.n_sub = substeps_per_period(self.control_period_s, robot.timestep_s)
        self._period = 0
        self.state = PlanarState.at_rest(np.zeros(3), robot.n_wheels)
        self._delay = CommandDelay(self.n_sub, 0, robot.n_wheels)
        self._imu: np.ndarray | None = None

    def set_sensor_stream(self, enabled: bool) -> None:
        """Attach the period's ideal :class:`~mecanum_sim.physics.samples.RawStream` to every outcome (or not)."""
        self._imu = SensorIndex.from_model(self.model, self.robot.index).imu_position if enabled else None

    def set_actuation_delay(self, steps: int) -> None:
        """Delay every command by ``steps`` physics steps (from the next episode on)."""
        self._delay = CommandDelay(self.n_sub, steps, self.robot.n_wheels)

    def configure(self, physics: PhysicsParameters) -> None:
        """The ideal model has no friction, mass or servo: nothing to apply."""

    def reset(self, pose: np.ndarray) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self._period = 0
        self._delay.reset()
        self.state = PlanarState.at_rest(pose, self.robot.n_wheels)

    def step(
        self, command: np.ndarray, events: tuple[PushEvent, ...] = (), observer: FrameSampler | None = None
    ) -> StepOutcome:
        dt, n = self.robot.timestep_s, self.n_sub
        base = self._period * n  # global index of this period's first physics step
        t0 = self._period * self.control_period_s
        runs = self._delay.segments(self._period, command)
        # Integrate piecewise between frame samples, pushes and command changes, exactly (closed form).
        cuts = {n} | {lo for lo, _, _ in runs if lo > 0}
        if observer is not None:
            fe = observer.every
            # Frames sit on a global grid of physics steps, so their spacing is uniform across periods.
            cuts.update(g - base for g in range((base // fe + 1) * fe, base + n + 1, fe))
        jumps = {e.step - base: e.disturbance for e in events}
        cuts.update(jumps)
        pose, angles = self.state.pose, self.state.wheel_angles
        samples = _Samples(n, self.robot.n_wheels) if self._imu is not None else None
        push, done = None, 0
        for cut in sorted(cuts):
            cmd = next(c for lo, hi, c in runs if lo <= done < hi)
            twist = self.robot.wheel_to_body @ cmd
            if samples is not None:
                samples.add(done, cut, pose, angles, cmd, twist, dt)
            pose = integrate_pose(pose, twist, (cut - done) * dt)
            angles = angles + cmd * (cut - done) * dt
            done = cut
            if cut in jumps:
                d = jumps[cut]
                pose[:2] += d.offset
                push = jump_report(d, dt)
                if samples is not None and cut > 0:  # the sample of this step is after the jump
                    samples.pose[cut - 1, :2] += d.offset
            if observer is not None and (base + cut) % observer.every == 0:
                self.state = PlanarState(pose, self.state.wheel_speeds, angles, self.state.twist, self.state.slip)
                observer.sample(t0 + cut * dt, self)
        self._period += 1
        weights = np.array([hi - lo for lo, hi, _ in runs], dtype=float) / n
        mean_cmd = command.copy() if len(runs) == 1 else weights @ np.array([c for _, _, c in runs])
        twist = self.robot.wheel_to_body @ mean_cmd
        self.state = PlanarState(pose, mean_cmd, angles, twist, np.zeros(3))
        stream = None if samples is None else samples.stream(base, dt, pose, self._imu, self.model.opt.gravity)
        return StepOutcome(push=push, samples=stream)

    def body_poses(self) -> tuple[np.ndarray, np.ndarray]:
        place_chassis(self.model, self.data, self.robot, self.state.pose)
        self.data.qpos[self.robot.index.wheel_qpos] = self.state.wheel_angles
        mujoco.mj_kinematics(self.model, self.data)
        # Cameras and lights too, so a render is lit as on the mujoco backend (mj_step computes them there).
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        return self.data.xpos.copy(), self.data.xquat.copy()

    def get_state(self) -> _Snapshot:
        return _Snapshot(self.name, self.robot.n_wheels, self._period, self.state, self._delay.history)

    def set_state(self, state: _Snapshot) -> None:
        if not isinstance(state, _Snapshot) or state.backend != self.name or state.n_wheels != self.robot.n_wheels:
            raise ConfigError(
                "this state comes from another backend or robot; restore it on an env made with the same arguments"
            )
        self._period = state.period
        self.state = state.state
        self._delay.history = state.delay


class _Samples:
    """The per-step samples of one kinematic period, filled piece by piece."""

    def __init__(self, n: int, n_wheels: int) -> None:
        self.wheel, self.pose, self.twist = np.empty((n, n_wheels)), np.empty((n, 3)), np.empty((n, 3))

    def add(self, lo: int, hi: int, pose, angles, cmd, twist, dt: float) -> None:
        """Steps lo+1..hi of a piece with constant command ``cmd`` and body ``twist``, from ``pose``, ``angles``."""
        times = dt * np.arange(1, hi - lo + 1)
        self.wheel[lo:hi] = angles + np.outer(times, cmd)
        self.pose[lo:hi] = _poses_along(pose, twist, times)
        self.twist[lo:hi] = twist

    def stream(self, base: int, dt: float, pose_end, imu: np.ndarray, gravity: np.ndarray) -> RawStream:
        """The RawStream of the period (its last pose exactly the period's end pose)."""
        self.pose[-1] = pose_end
        vx, vy, om = self.twist.T
        accel = np.column_stack((-om * vy - om * om * imu[0], om * vx - om * om * imu[1], np.zeros_like(om)))
        gyro = np.column_stack((np.zeros_like(om), np.zeros_like(om), om))
        t = (base + np.arange(1, len(om) + 1)) * dt
        return RawStream(t, self.wheel, gyro, accel - gravity, self.pose)
