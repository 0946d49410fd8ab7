"""Open-loop measurements of the MuJoCo chassis: twist accuracy, slip and ride ripple.

These drive the wheels with the inverse kinematics of a commanded body twist
and measure what the physics does. The tests assert on them and
``benchmarks/chassis_report.py`` prints them for the README.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from mecanum_sim.kinematics import ChassisKinematics
from mecanum_sim.model import ChassisIndex
from mecanum_sim.robot import ChassisState, read_state

__all__ = ["ChassisState", "read_state", "TwistResponse", "drive_twist", "REFERENCE_TWISTS"]

#: The open-loop test cases of the chassis [vx m/s, vy m/s, omega rad/s] (tests and README).
REFERENCE_TWISTS = {
    "forward": (0.3, 0.0, 0.0),
    "strafe": (0.0, 0.3, 0.0),
    "diagonal": (0.2, 0.2, 0.0),
    "rotation": (0.0, 0.0, 0.5),
    "translate+rotate": (0.25, 0.15, 0.4),
}


@dataclass(frozen=True)
class TwistResponse:
    """What the chassis did for a constant commanded body twist.

    Attributes:
        commanded: Commanded body twist [m/s, m/s, rad/s].
        measured: Mean measured body twist after the transient.
        implied: Mean body twist the measured wheel speeds imply (no-slip kinematics).
        transient_slip: Integral of |implied - measured| (x, y, yaw) over the transient [m, m, rad].
        height_ripple: Peak-to-peak height of P after the transient [m].
        mean_height: Mean height of P after the transient [m].
        yaw_rate_ripple: Peak-to-peak yaw rate after the transient [rad/s].
        warnings: Sum of MuJoCo warning counters at the end.
    """

    commanded: np.ndarray
    measured: np.ndarray
    implied: np.ndarray
    transient_slip: np.ndarray
    height_ripple: float
    mean_height: float
    yaw_rate_ripple: float
    warnings: int

    @property
    def ratio(self) -> np.ndarray:
        """Measured over commanded, per non-zero component (NaN where commanded is 0)."""
        cmd = np.where(self.commanded == 0.0, np.nan, self.commanded)
        return self.measured / cmd


def drive_twist(
    model: mujoco.MjModel,
    kinematics: ChassisKinematics,
    twist: np.ndarray,
    *,
    settle_s: float = 2.0,
    measure_s: float = 2.0,
) -> TwistResponse:
    """Command the wheel speeds of ``twist`` from rest and measure the response."""
    index = ChassisIndex(model)
    data = mujoco.MjData(model)
    twist = np.asarray(twist, dtype=float)
    data.ctrl[index.actuators] = kinematics.wheel_from_body @ twist
    dt = model.opt.timestep
    n_settle = int(round(settle_s / dt))
    n_measure = int(round(measure_s / dt))
    body_from_wheel = kinematics.body_from_wheel
    slip = np.zeros(3)
    measured, implied, heights = [], [], []
    for i in range(n_settle + n_measure):
        mujoco.mj_step(model, data)
        s = read_state(index, data)
        imp = body_from_wheel @ s.wheel_speeds
        if i < n_settle:
            slip += np.abs(imp - s.twist) * dt
        else:
            measured.append(s.twist)
            implied.append(imp)
            heights.append(s.height)
    measured = np.array(measured)
    return TwistResponse(
        commanded=twist,
        measured=measured.mean(axis=0),
        implied=np.mean(implied, axis=0),
        transient_slip=slip,
        height_ripple=float(np.ptp(heights)),
        mean_height=float(np.mean(heights)),
        yaw_rate_ripple=float(np.ptp(measured[:, 2])),
        warnings=int(data.warning.number.sum()),
    )
