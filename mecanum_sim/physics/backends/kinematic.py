"""The paper's ideal chassis: Eq. 8 integrated exactly, no contact, no slip.

This is what the paper's SIMULINK results were made with and the no-slip
reference that slip is measured against. The body twist ``wheel_to_body @ u``
is held over the control period and the pose integrated in closed form
(:func:`~mecanum_sim.physics.kinematics.integrate_pose`); a push is an instantaneous
jump of the pose, as in the paper. The MuJoCo model is only used to place the
bodies for frames and rendering.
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
from mecanum_sim.physics.disturbance import jump_report
from mecanum_sim.physics.frames import FrameSampler
from mecanum_sim.physics.kinematics import integrate_pose
from mecanum_sim.physics.robot import RobotSpec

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

    def configure(self, physics: PhysicsParameters) -> None:
        """The ideal model has no friction, mass or servo: nothing to apply."""

    def reset(self, pose: np.ndarray) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self._period = 0
        self.state = PlanarState.at_rest(pose, self.robot.n_wheels)

    def step(
        self, command: np.ndarray, events: tuple[PushEvent, ...] = (), observer: FrameSampler | None = None
    ) -> StepOutcome:
        twist = self.robot.wheel_to_body @ command
        dt = self.robot.timestep_s
        base = self._period * self.n_sub  # global index of this period's first physics step
        t0 = self._period * self.control_period_s
        # Integrate piecewise between frame samples and pushes, exactly (closed form).
        cuts = {self.n_sub}
        if observer is not None:
            fe = observer.every
            # Frames sit on a global grid of physics steps, so their spacing is uniform across periods.
            cuts.update(g - base for g in range((base // fe + 1) * fe, base + self.n_sub + 1, fe))
        jumps = {e.step - base: e.disturbance for e in events}
        cuts.update(jumps)
        pose, angles = self.state.pose, self.state.wheel_angles
        push, done = None, 0
        for cut in sorted(cuts):
            pose = integrate_pose(pose, twist, (cut - done) * dt)
            angles = angles + command * (cut - done) * dt
            done = cut
            if cut in jumps:
                d = jumps[cut]
                pose[:2] += d.offset
                push = jump_report(d, dt)
            if observer is not None and (base + cut) % observer.every == 0:
                self.state = PlanarState(pose, self.state.wheel_speeds, angles, self.state.twist, self.state.slip)
                observer.sample(t0 + cut * dt, self)
        self._period += 1
        self.state = PlanarState(pose, command.copy(), angles, twist, np.zeros(3))
        return StepOutcome(push=push)

    def body_poses(self) -> tuple[np.ndarray, np.ndarray]:
        place_chassis(self.model, self.data, self.robot, self.state.pose)
        self.data.qpos[self.robot.index.wheel_qpos] = self.state.wheel_angles
        mujoco.mj_kinematics(self.model, self.data)
        # Cameras and lights too, so a render is lit as on the mujoco backend (mj_step computes them there).
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        return self.data.xpos.copy(), self.data.xquat.copy()

    def get_state(self) -> _Snapshot:
        return _Snapshot(self.name, self.robot.n_wheels, self._period, self.state)

    def set_state(self, state: _Snapshot) -> None:
        if not isinstance(state, _Snapshot) or state.backend != self.name or state.n_wheels != self.robot.n_wheels:
            raise ConfigError(
                "this state comes from another backend or robot; restore it on an env made with the same arguments"
            )
        self._period = state.period
        self.state = state.state
