"""Physics fault detection: a broken simulation ends the episode with a named reason.

Contact physics can fail quietly: a floor friction far outside the physical
range lets the chassis sink through the floor, a huge force pulse launches it,
a bad state makes MuJoCo reset itself with a warning. Instead of carrying on
with a state nobody asked for (and reporting it as "off_path"), the MuJoCo
backend checks after every control period, against the state the episode
started from, and ends the episode with ``termination_reason =
"physics_fault: <kind>"`` and the details in ``info["fault"]``.

Kinds (:data:`FAULT_KINDS`):

* ``mujoco_warning``: a MuJoCo warning counter rose (e.g. ``mjWARN_BADQACC``);
* ``non_finite``: NaN or inf in ``qpos`` / ``qvel``;
* ``tilted``: the chassis' z axis is more than ``max_tilt_rad`` from vertical;
* ``below_floor``: the chassis dropped more than ``sink_m`` below its start
  height, or a wheel centre by more than half its rolling radius;
* ``airborne``: the chassis rose more than ``lift_m`` above its start height;
* ``overspeed``: the chassis moves faster than ``max_speed_mps`` / ``max_yaw_rate``,
  or a wheel spins faster than ``max_wheel_speed_factor`` x its command limit.

The defaults are far outside anything the shipped chassis does on a valid
floor (measured: height within 1 mm of the start, tilt < 0.02 rad, speeds
< 5 m/s even during a 1 m push) and far inside what a broken simulation does.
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
    """

    sink_m: float = 0.015
    lift_m: float = 0.05
    max_tilt_rad: float = float(np.deg2rad(20.0))
    max_speed_mps: float = 10.0
    max_yaw_rate: float = 30.0
    max_wheel_speed_factor: float = 10.0


class FaultMonitor:
    """Checks a MuJoCo state against the state its episode started from.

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
        self._wheel_limit = np.maximum(np.abs(robot.wheel_speed_low), np.abs(robot.wheel_speed_high))

    def start(self, data: mujoco.MjData) -> None:
        """Remember the start state (after ``mj_forward``) of a new episode."""
        self._warnings0 = data.warning.number.copy()
        self._height0 = float(data.qpos[self.robot.index.qpos + 2])
        self._wheel_height0 = data.xpos[self.robot.index.wheel_bodies, 2].copy()

    @property
    def baseline(self) -> tuple[np.ndarray, float, np.ndarray]:
        """What :meth:`start` stored (part of a backend snapshot)."""
        return self._warnings0.copy(), self._height0, self._wheel_height0.copy()

    def restore(self, baseline: tuple[np.ndarray, float, np.ndarray]) -> None:
        """Restore a :attr:`baseline`."""
        self._warnings0, self._height0, self._wheel_height0 = baseline[0].copy(), baseline[1], baseline[2].copy()

    def check(self, data: mujoco.MjData) -> Fault | None:
        """The first fault of ``data`` in the order of :data:`FAULT_KINDS`, or None."""
        counts = data.warning.number.copy()
        new = np.nonzero(counts > self._warnings0)[0]
        if len(new):
            return Fault("mujoco_warning", ", ".join(mujoco.mjtWarning(i).name for i in new))
        if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
            return Fault("non_finite", "the state has NaN or inf entries")
        return self._check_pose(data) or self._check_speed(data)

    def _check_pose(self, data: mujoco.MjData) -> Fault | None:
        index, lim = self.robot.index, self.limits
        z = float(data.qpos[index.qpos + 2])
        mujoco.mj_kinematics(self.model, data)
        up = float(data.xmat[index.body][8])
        tilt = float(np.arccos(np.clip(up, -1.0, 1.0)))
        if tilt > lim.max_tilt_rad:
            return Fault(
                "tilted", f"chassis tilted by {np.rad2deg(tilt):.1f} deg (limit {np.rad2deg(lim.max_tilt_rad):.0f} deg)"
            )
        wheel_drop = self._wheel_height0 - data.xpos[index.wheel_bodies, 2]
        radius = self.robot.geometry.rolling_radius
        if z < self._height0 - lim.sink_m or np.any(wheel_drop > 0.5 * radius):
            return Fault(
                "below_floor",
                f"chassis height {z:.4f} m (start {self._height0:.4f} m, limit -{lim.sink_m} m), "
                f"largest wheel drop {wheel_drop.max():.4f} m (limit half the rolling radius)",
            )
        if z > self._height0 + lim.lift_m:
            return Fault(
                "airborne", f"chassis height {z:.4f} m, more than {lim.lift_m} m above the start {self._height0:.4f} m"
            )
        return None

    def _check_speed(self, data: mujoco.MjData) -> Fault | None:
        index, lim = self.robot.index, self.limits
        speed = float(np.hypot(*data.qvel[index.qvel : index.qvel + 2]))
        yaw_rate = abs(float(data.qvel[index.qvel + 5]))
        wheel = np.abs(data.qvel[index.wheel_dofs])
        if (
            speed > lim.max_speed_mps
            or yaw_rate > lim.max_yaw_rate
            or np.any(wheel > lim.max_wheel_speed_factor * self._wheel_limit)
        ):
            return Fault(
                "overspeed",
                f"chassis speed {speed:.3g} m/s (limit {lim.max_speed_mps}), yaw rate {yaw_rate:.3g} rad/s "
                f"(limit {lim.max_yaw_rate}), fastest wheel {wheel.max():.3g} rad/s "
                f"(limit {lim.max_wheel_speed_factor:g} x the command limit)",
            )
        return None
