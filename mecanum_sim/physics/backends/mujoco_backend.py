"""MuJoCo contact physics of the chassis: rollers, slip, the push as a real force.

One :meth:`MuJoCoBackend.step` holds the wheel-speed command on the velocity
servos for the period's physics steps. A push event is planned at its physics
step from the state there (:func:`~mecanum_sim.physics.push.plan_push`) and applied as
a guided ``xfrc_applied`` pulse (:class:`~mecanum_sim.physics.push.LivePush`), or as a
jump (:func:`~mecanum_sim.physics.push.apply_jump`), stepping one physics step at a
time while the pulse lasts; otherwise physics runs in chunks up to the next
frame sample.
After the period the planar state is read from the free joint and the wheel
hinges, after :class:`~mecanum_sim.physics.backends.faults.FaultMonitor` has checked
the state for physics faults (warnings, NaN, sinking, lift-off, tilt, overspeed).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from mecanum_sim.errors import ConfigError
from mecanum_sim.physics.backends.base import (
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
from mecanum_sim.physics.robot import RobotSpec, read_state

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
        self.state = PlanarState.at_rest(pose, self.robot.n_wheels)

    def step(
        self, command: np.ndarray, events: tuple[PushEvent, ...] = (), observer: FrameSampler | None = None
    ) -> StepOutcome:
        start = self._begin(command)
        return self._finish(start, self._run(self._period * self.n_sub, events, observer))

    def _begin(self, command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Start a period: hold ``command``; returns what :meth:`_finish` needs (wheel angles and pose before it)."""
        d, index = self.data, self.robot.index
        d.ctrl[index.actuators] = command
        return d.qpos[index.wheel_qpos].copy(), self.state.pose

    def _finish(self, start: tuple[np.ndarray, np.ndarray], push) -> StepOutcome:
        """End a period begun by :meth:`_begin` whose physics has run: check faults, read the planar state."""
        d, index = self.data, self.robot.index
        angles0, pose0 = start
        self._period += 1
        fault = self.faults.check(d)
        if fault is not None:
            return StepOutcome(push=push, fault=fault)
        pose = read_state(index, d).pose
        # Keep phi continuous across +-pi (the kinematic backend never wraps it either).
        pose[2] = pose0[2] + wrap_angle(pose[2] - pose0[2])
        wheel_speeds = (d.qpos[index.wheel_qpos] - angles0) / self.control_period_s
        twist = twist_between(pose0, pose, self.control_period_s)
        slip = self.robot.wheel_to_body @ wheel_speeds - twist
        self.state = PlanarState(pose, wheel_speeds, d.qpos[index.wheel_qpos].copy(), twist, slip)
        return StepOutcome(push=push)

    def _run(self, base: int, events: tuple[PushEvent, ...], observer: FrameSampler | None):
        """Physics for one period: one step at a time during a pulse, up to the next frame otherwise.

        Returns the :class:`~mecanum_sim.physics.disturbance.PushReport` of a push that started, else None.
        """
        m, d, index = self.model, self.data, self.robot.index
        n, dt = self.n_sub, self.robot.timestep_s
        t0 = self._period * self.control_period_s
        starts = {e.step - base: e.disturbance for e in events if 0 <= e.step - base < n}
        push, i = None, 0
        while i < n:
            stop = n
            if observer is not None:
                stop = min(n, ((base + i) // observer.every + 1) * observer.every - base)
            if i in starts:  # the push starts now: plan it from this state (data untouched), then apply it
                push = plan_push(m, d, index.body, index.qpos, starts[i])
                if push.mode == "jump":
                    apply_jump(m, d, index.qpos, push.offset)
                else:
                    self._pulse = start_push(m, d, push)
            stop = min([stop] + [j for j in starts if j > i])
            pulsing = self._pulse is not None
            if pulsing:
                d.xfrc_applied[index.body], self._pulse = self._pulse.advance(m, d)
                stop = i + 1
            mujoco.mj_step(m, d, nstep=stop - i)
            i = stop
            if pulsing and self._pulse is None:
                d.xfrc_applied[index.body] = 0.0
            if observer is not None and (base + i) % observer.every == 0:
                observer.sample(t0 + i * dt, self)
        return push

    def body_poses(self) -> tuple[np.ndarray, np.ndarray]:
        # After mj_step the body poses lag qpos by one step; refresh them.
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.xpos.copy(), self.data.xquat.copy()

    def get_state(self) -> _Snapshot:
        physics = np.empty(mujoco.mj_stateSize(self.model, _STATE_SPEC))
        mujoco.mj_getState(self.model, self.data, physics, _STATE_SPEC)
        return _Snapshot(self.name, self._period, self.state, self._pulse, physics, self.faults.baseline)

    def set_state(self, state: _Snapshot) -> None:
        if (
            not isinstance(state, _Snapshot)
            or state.backend != self.name
            or state.physics.shape != (mujoco.mj_stateSize(self.model, _STATE_SPEC),)
        ):
            raise ConfigError(
                "this state comes from an env with another backend or model; restore it on an env made with the same arguments"
            )
        self._period = state.period
        self.state = state.state
        self._pulse = state.pulse
        self.faults.restore(state.fault_baseline)
        mujoco.mj_setState(self.model, self.data, state.physics, _STATE_SPEC)
