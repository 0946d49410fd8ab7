"""MuJoCo contact physics of the chassis: rollers, slip, the push as a real force.

One :meth:`MuJoCoBackend.step` holds the wheel-speed command on the velocity servos (delayed by
:class:`~mecanum_sim.physics.backends.base.CommandDelay` when asked) for the period's physics steps,
one ``mj_step`` at a time so that every step's state is kept in preallocated buffers. A push event is
planned at its physics step from the state there (:func:`~mecanum_sim.physics.push.plan_push`) and applied
as a guided ``xfrc_applied`` pulse (:class:`~mecanum_sim.physics.push.LivePush`) or as a jump
(:func:`~mecanum_sim.physics.push.apply_jump`). After the period the
:class:`~mecanum_sim.physics.backends.faults.FaultMonitor` checks every step's state, then the planar state
is read from the free joint and the wheel hinges.

Sensor stream: MuJoCo evaluates sensors inside ``mj_step`` before it integrates, so ``sensordata`` after
step k describes the state after step k - 1. The stream therefore takes the sensordata of steps 2..n of a
period and, for the state after the last step, one ``mj_forward`` at the period's end (the next ``mj_step``
recomputes the same quantities, so the physics is unchanged).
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
from mecanum_sim.physics.backends.faults import FaultLimits, FaultMonitor
from mecanum_sim.physics.backends.kinematic import place_chassis
from mecanum_sim.physics.frames import FrameSampler
from mecanum_sim.physics.kinematics import twist_between, wrap_angle
from mecanum_sim.physics.push import LivePush, apply_jump, plan_push, start_push
from mecanum_sim.physics.robot import RobotSpec, SensorIndex, read_state

__all__ = ["MuJoCoBackend"]

_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


@dataclass(frozen=True)
class _Snapshot:
    backend: str
    period: int
    state: PlanarState
    pulse: LivePush | None
    physics: np.ndarray
    fault_baseline: tuple
    delay: tuple


class MuJoCoBackend:
    """Contact physics of the MJCF chassis.

    Args:
        model: The chassis scene.
        robot: The chassis spec of ``model``.
        control_period_s: Length of one :meth:`step` [s], a multiple of the timestep.
        fault_limits: Thresholds of the physics fault checks.
    """

    name = "mujoco"

    def __init__(
        self,
        model: mujoco.MjModel,
        robot: RobotSpec,
        control_period_s: float,
        fault_limits: FaultLimits = FaultLimits(),
    ) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.robot = robot
        self.control_period_s = float(control_period_s)
        self.n_sub = substeps_per_period(self.control_period_s, robot.timestep_s)
        self._qpos0 = model.qpos0.copy()
        self._period = 0
        self._pulse: LivePush | None = None  # the push in progress, an immutable snapshot
        self.faults = FaultMonitor(model, robot, fault_limits)
        self._floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        body = robot.index.body
        self._nominal = (
            None if self._floor < 0 else float(model.geom_friction[self._floor, 0]),
            float(model.body_mass[body]),
            model.body_ipos[body].copy(),
        )
        self.state = PlanarState.at_rest(np.zeros(3), robot.n_wheels)
        self._delay = CommandDelay(self.n_sub, 0, robot.n_wheels)
        self._qpos = np.empty((self.n_sub, model.nq))
        self._qvel = np.empty((self.n_sub, model.nv))
        self._sensors: SensorIndex | None = None
        self._sensordata: np.ndarray | None = None

    def set_sensor_stream(self, enabled: bool) -> None:
        """Attach the period's :class:`~mecanum_sim.physics.samples.RawStream` to every step's outcome (or not)."""
        self._sensors = SensorIndex.from_model(self.model, self.robot.index) if enabled else None
        self._sensordata = np.empty((self.n_sub + 1, self.model.nsensordata)) if enabled else None

    def set_actuation_delay(self, steps: int) -> None:
        """Delay every command by ``steps`` physics steps (from the next episode on)."""
        self._delay = CommandDelay(self.n_sub, steps, self.robot.n_wheels)

    def configure(self, physics: PhysicsParameters) -> None:
        """Set the floor friction and the chassis mass and centre of mass of the next episode.

        The payload is a point mass at the chassis' centre of mass moved by
        ``com_offset_m``: the combined centre of mass moves by the mass-weighted
        share of the offset; the inertia tensor is kept (a stated simplification).
        """
        m, body = self.model, self.robot.index.body
        friction0, mass0, ipos0 = self._nominal
        if physics.floor_friction is not None:
            if self._floor < 0:
                raise ConfigError("this model has no geom named 'floor', so its friction cannot be randomised.")
            m.geom_friction[self._floor, 0] = physics.floor_friction
        elif friction0 is not None:
            m.geom_friction[self._floor, 0] = friction0
        m.body_mass[body] = mass0 + physics.payload_kg
        shift = np.zeros(3)
        if physics.payload_kg > 0:
            shift[:2] = np.asarray(physics.com_offset_m) * physics.payload_kg / (mass0 + physics.payload_kg)
        m.body_ipos[body] = ipos0 + shift

    def reset(self, pose: np.ndarray) -> None:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = self._qpos0
        place_chassis(m, d, self.robot, pose)
        mujoco.mj_forward(m, d)
        self.faults.start(d)
        self._period = 0
        self._pulse = None
        self._delay.reset()
        self.state = PlanarState.at_rest(pose, self.robot.n_wheels)

    def step(
        self, command: np.ndarray, events: tuple[PushEvent, ...] = (), observer: FrameSampler | None = None
    ) -> StepOutcome:
        angles0 = self.data.qpos[self.robot.index.wheel_qpos].copy()
        runs = self._delay.segments(self._period, command)
        push = self._run(self._period * self.n_sub, runs, events, observer)
        return self._finish(angles0, self.state.pose, push)

    def _finish(self, angles0: np.ndarray, pose0: np.ndarray, push) -> StepOutcome:
        """End a period whose physics has run: check every step for faults, read the planar state and samples."""
        d, index, dt = self.data, self.robot.index, self.robot.timestep_s
        t = (self._period * self.n_sub + np.arange(1, self.n_sub + 1)) * dt
        self._period += 1
        fault = self.faults.check_steps(d, self._qpos, self._qvel, t)
        if fault is not None:
            return StepOutcome(push=push, fault=fault)
        pose = read_state(index, d).pose
        # Keep phi continuous across +-pi (the kinematic backend never wraps it either).
        pose[2] = pose0[2] + wrap_angle(pose[2] - pose0[2])
        wheel_speeds = (d.qpos[index.wheel_qpos] - angles0) / self.control_period_s
        twist = twist_between(pose0, pose, self.control_period_s)
        slip = self.robot.wheel_to_body @ wheel_speeds - twist
        self.state = PlanarState(pose, wheel_speeds, d.qpos[index.wheel_qpos].copy(), twist, slip)
        samples = None if self._sensors is None else self._sensors.stream(t, self._sensordata[1:], pose0[2])
        return StepOutcome(push=push, samples=samples)

    def _run(self, base: int, runs, events: tuple[PushEvent, ...], observer: FrameSampler | None):
        """Physics of one period, one step at a time, every state kept; the PushReport of a push that started."""
        m, d, index = self.model, self.data, self.robot.index
        n, dt = self.n_sub, self.robot.timestep_s
        t0 = self._period * self.control_period_s
        starts = {e.step - base: e.disturbance for e in events if 0 <= e.step - base < n}
        commands = {lo: cmd for lo, _, cmd in runs}
        qpos, qvel, sensordata = d.qpos, d.qvel, d.sensordata
        rows = self._sensordata
        push = None
        for i in range(n):
            if i in commands:
                d.ctrl[index.actuators] = commands[i]
            if i in starts:  # the push starts now: plan it from this state (data untouched), then apply it
                push = plan_push(m, d, index.body, index.qpos, starts[i])
                if push.mode == "jump":
                    apply_jump(m, d, index.qpos, push.offset)
                else:
                    self._pulse = start_push(m, d, push)
            pulsing = self._pulse is not None
            if pulsing:
                d.xfrc_applied[index.body], self._pulse = self._pulse.advance(m, d)
            mujoco.mj_step(m, d)
            self._qpos[i] = qpos
            self._qvel[i] = qvel
            if rows is not None:
                rows[i] = sensordata
            if pulsing and self._pulse is None:
                d.xfrc_applied[index.body] = 0.0
            if observer is not None and (base + i + 1) % observer.every == 0:
                observer.sample(t0 + (i + 1) * dt, self)
        if rows is not None:
            mujoco.mj_forward(m, d)
            rows[n] = sensordata
        return push

    def body_poses(self) -> tuple[np.ndarray, np.ndarray]:
        # After mj_step the body poses lag qpos by one step; refresh them.
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.xpos.copy(), self.data.xquat.copy()

    def get_state(self) -> _Snapshot:
        physics = np.empty(mujoco.mj_stateSize(self.model, _STATE_SPEC))
        mujoco.mj_getState(self.model, self.data, physics, _STATE_SPEC)
        baseline = self.faults.baseline
        return _Snapshot(self.name, self._period, self.state, self._pulse, physics, baseline, self._delay.history)

    def set_state(self, state: _Snapshot) -> None:
        if (
            not isinstance(state, _Snapshot)
            or state.backend != self.name
            or state.physics.shape != (mujoco.mj_stateSize(self.model, _STATE_SPEC),)
        ):
            raise ConfigError(
                "this state comes from an env with another backend or model; "
                "restore it on an env made with the same arguments"
            )
        self._period = state.period
        self.state = state.state
        self._pulse = state.pulse
        self.faults.restore(state.fault_baseline)
        self._delay.history = state.delay
        mujoco.mj_setState(self.model, self.data, state.physics, _STATE_SPEC)
