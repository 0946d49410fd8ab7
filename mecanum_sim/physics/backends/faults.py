"""Physics fault detection: a broken simulation ends the episode with a named reason.

A floor friction far outside the physical range, a huge force pulse or a bad state can break contact physics
quietly. The MuJoCo backend checks the state after every physics step (the period's samples, vectorised)
against the state the episode started from, and the env ends the episode with
``termination_reason = "physics_fault: <kind>"`` and the details in ``info["fault"]``.

Kinds (:data:`FAULT_KINDS`):

* ``mujoco_warning``: a MuJoCo warning counter rose (e.g. ``mjWARN_BADQACC``);
* ``non_finite``: NaN or inf in ``qpos`` / ``qvel``;
* ``tilted``: the chassis' z axis is more than ``max_tilt_rad`` from vertical;
* ``below_floor``: the chassis dropped more than ``sink_m`` below its start
  height, or a wheel centre by more than half its rolling radius;
* ``airborne``: the chassis rose more than ``lift_m`` above its start height, or every wheel centre
  more than ``wheel_lift_m`` above its own;
* ``overspeed``: the chassis moves faster than ``max_speed_mps`` / ``max_yaw_rate``,
  or a wheel spins faster than ``max_wheel_speed_factor`` x its command limit.

The defaults lie far outside what the shipped chassis does on a valid floor (docs/sensing.md) and far
inside what a broken simulation does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np

from mecanum_sim.physics.robot import RobotSpec

__all__ = ["FAULT_KINDS", "Fault", "FaultLimits", "FaultMonitor"]

FAULT_KINDS = ("mujoco_warning", "non_finite", "tilted", "below_floor", "airborne", "overspeed")


class Fault(NamedTuple):
    """A detected fault: its kind (one of :data:`FAULT_KINDS`) and a sentence with the measured values."""

    kind: str
    detail: str


@dataclass(frozen=True)
class FaultLimits:
    """Thresholds of :class:`FaultMonitor`.

    Attributes:
        sink_m: Largest drop of the chassis below its start height [m].
        lift_m: Largest rise of the chassis above its start height [m].
        max_tilt_rad: Largest angle of the chassis z axis from vertical [rad].
        max_speed_mps: Largest horizontal speed of the chassis [m/s].
        max_yaw_rate: Largest yaw rate of the chassis [rad/s].
        max_wheel_speed_factor: Largest wheel speed as a multiple of its command limit [-].
        wheel_lift_m: Largest rise of every wheel centre at once above its start height [m].
    """

    sink_m: float = 0.015
    lift_m: float = 0.05
    max_tilt_rad: float = float(np.deg2rad(20.0))
    max_speed_mps: float = 10.0
    max_yaw_rate: float = 30.0
    max_wheel_speed_factor: float = 10.0
    wheel_lift_m: float = 0.01


class FaultMonitor:
    """Checks MuJoCo states against the state their episode started from.

    Args:
        model: The chassis scene.
        robot: Its chassis spec.
        limits: Thresholds.
    """

    def __init__(self, model: mujoco.MjModel, robot: RobotSpec, limits: FaultLimits = FaultLimits()) -> None:
        self.model = model
        self.robot = robot
        self.limits = limits
        self._warnings0 = np.zeros(int(mujoco.mjtWarning.mjNWARNING), dtype=int)
        self._height0 = 0.0
        self._wheel_height0 = np.zeros(robot.n_wheels)
        self._wheel_offsets = model.body_pos[robot.index.wheel_bodies].T.copy()  # (3, W) in the chassis frame
        self._wheel_limit = np.maximum(np.abs(robot.wheel_speed_low), np.abs(robot.wheel_speed_high))

    def start(self, data: mujoco.MjData) -> None:
        """Remember the start state of a new episode."""
        self._warnings0 = data.warning.number.copy()
        self._height0 = float(data.qpos[self.robot.index.qpos + 2])
        self._wheel_height0 = self._wheel_heights(data.qpos[None, :])[0]

    @property
    def baseline(self) -> tuple[np.ndarray, float, np.ndarray]:
        """What :meth:`start` stored (part of a backend snapshot)."""
        return self._warnings0.copy(), self._height0, self._wheel_height0.copy()

    def restore(self, baseline: tuple[np.ndarray, float, np.ndarray]) -> None:
        """Restore a :attr:`baseline`."""
        self._warnings0, self._height0, self._wheel_height0 = baseline[0].copy(), baseline[1], baseline[2].copy()

    def check(self, data: mujoco.MjData) -> Fault | None:
        """The first fault of the current state of ``data`` in the order of :data:`FAULT_KINDS`, or None."""
        return self.check_steps(data, data.qpos[None, :], data.qvel[None, :], np.zeros(1))

    def check_steps(self, data: mujoco.MjData, qpos: np.ndarray, qvel: np.ndarray, t: np.ndarray) -> Fault | None:
        """The first fault over the states after every physics step of a period, or None.

        Args:
            data: The simulation (for its warning counters).
            qpos, qvel: (n, nq) and (n, nv) states after each step.
            t: (n,) their times [s].
        """
        counts = data.warning.number.copy()
        new = np.nonzero(counts > self._warnings0)[0]
        if len(new):
            return Fault("mujoco_warning", ", ".join(mujoco.mjtWarning(i).name for i in new))
        finite = np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1)
        if not finite.all():
            return Fault("non_finite", f"the state has NaN or inf entries at t = {t[np.argmin(finite)]:.3f} s")
        return self._check_pose(qpos, t) or self._check_speed(qvel, t)

    def _wheel_heights(self, qpos: np.ndarray) -> np.ndarray:
        """World heights (n, W) of the wheel centres: the chassis height plus the z row of its rotation."""
        q = self.robot.index.qpos
        qw, qx, qy, qz = qpos[:, q + 3 : q + 7].T
        z_row = np.column_stack((2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy)))
        return qpos[:, q + 2, None] + z_row @ self._wheel_offsets

    def _check_pose(self, qpos: np.ndarray, t: np.ndarray) -> Fault | None:
        q, lim = self.robot.index.qpos, self.limits
        z = qpos[:, q + 2]
        qx, qy = qpos[:, q + 4], qpos[:, q + 5]
        norm = np.sum(qpos[:, q + 3 : q + 7] ** 2, axis=1)
        tilt = np.arccos(np.clip(1.0 - 2.0 * (qx * qx + qy * qy) / norm, -1.0, 1.0))
        if np.any(tilt > lim.max_tilt_rad):
            i = int(np.argmax(tilt))
            return Fault(
                "tilted",
                f"chassis tilted by {np.rad2deg(tilt[i]):.1f} deg at t = {t[i]:.3f} s "
                f"(limit {np.rad2deg(lim.max_tilt_rad):.0f} deg)",
            )
        rise = self._wheel_heights(qpos) - self._wheel_height0
        radius = self.robot.geometry.rolling_radius
        sunk = (z < self._height0 - lim.sink_m) | np.any(rise < -0.5 * radius, axis=1)
        if sunk.any():
            i = int(np.argmax(sunk))
            return Fault(
                "below_floor",
                f"chassis height {z[i]:.4f} m at t = {t[i]:.3f} s (start {self._height0:.4f} m, "
                f"limit -{lim.sink_m} m), "
                f"largest wheel drop {-rise[i].min():.4f} m (limit half the rolling radius)",
            )
        lifted = (z > self._height0 + lim.lift_m) | np.all(rise > lim.wheel_lift_m, axis=1)
        if lifted.any():
            i = int(np.argmax(lifted))
            return Fault(
                "airborne",
                f"at t = {t[i]:.3f} s the chassis is {z[i] - self._height0:.4f} m above its start height "
                f"(limit {lim.lift_m} m) and its lowest wheel {rise[i].min():.4f} m (limit {lim.wheel_lift_m} m)",
            )
        return None

    def _check_speed(self, qvel: np.ndarray, t: np.ndarray) -> Fault | None:
        index, lim = self.robot.index, self.limits
        speed = np.hypot(qvel[:, index.qvel], qvel[:, index.qvel + 1])
        yaw_rate = np.abs(qvel[:, index.qvel + 5])
        wheel = np.abs(qvel[:, index.wheel_dofs])
        over = (
            (speed > lim.max_speed_mps)
            | (yaw_rate > lim.max_yaw_rate)
            | np.any(wheel > lim.max_wheel_speed_factor * self._wheel_limit, axis=1)
        )
        if over.any():
            i = int(np.argmax(over))
            return Fault(
                "overspeed",
                f"at t = {t[i]:.3f} s chassis speed {speed[i]:.3g} m/s (limit {lim.max_speed_mps}), yaw rate "
                f"{yaw_rate[i]:.3g} rad/s (limit {lim.max_yaw_rate}), fastest wheel {wheel[i].max():.3g} rad/s "
                f"(limit {lim.max_wheel_speed_factor:g} x the command limit)",
            )
        return None
