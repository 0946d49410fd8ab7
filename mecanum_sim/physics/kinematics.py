"""Mecanum chassis kinematics: the paper's Eqs. 1-8, from a table or from the MJCF.

Conventions used everywhere in the project:

* pose ``[x, y, phi]`` of the reference point P in the world frame [m, m, rad];
* body twist ``[vx, vy, omega]`` in the chassis frame [m/s, m/s, rad/s];
* wheel speeds ``u`` [rad/s], wheel order 1..4 = alpha 45, 135, -135, -45 deg
  (front-left, rear-left, rear-right, front-right), positive = the hinge's
  positive sense (for the default chassis: rolls the wheel towards +x).

``R(phi)`` is the paper's Eq. 2 (world -> body), so ``world_rate = R(phi).T @ twist``.
``wheel_from_body`` is the 4x3 matrix ``J2^-1 J1`` (Eqs. 5-7, without ``R``) and
``body_from_wheel`` its pseudo-inverse (Eq. 8), the 3x4 "wheel-to-body" matrix a
controller is handed.

The table form follows Siegwart's Swedish-wheel constraint used by the paper
(Eq. 3): row ``[sin(a+b+g), -cos(a+b+g), -l cos(b+g)]`` and ``J2 = r cos(g)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.se2 import wrap_angle
from mecanum_sim.errors import MecanumSimError

__all__ = [
    "WheelGeometry",
    "ChassisKinematics",
    "rotation",
    "paper_table",
    "default_chassis_table",
    "integrate_pose",
    "twist_between",
    "wrap_angle",
]


def rotation(phi: float) -> np.ndarray:
    """The paper's Eq. 2, ``R(theta)``: maps a world-frame twist into the body frame."""
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class WheelGeometry:
    """One row of the paper's Table 1 (Siegwart's Swedish-wheel parameters).

    Attributes:
        alpha: Angle of the wheel position seen from P, from chassis x [rad].
        beta: Angle of the wheel plane relative to the line P-wheel [rad].
        gamma: Angle between the driven (roller-axis) direction and the
            rolling direction [rad]; 0 for the paper's omni X-drive, +-45 deg
            for a Mecanum wheel.
        l: Distance of the wheel centre from P [m].
        r: Rolling radius [m].
    """

    alpha: float
    beta: float
    gamma: float
    l: float
    r: float


@dataclass(frozen=True)
class ChassisKinematics:
    """Rolling constraints of a 4-wheel chassis, J1 (4x3) and diag J2 (4,).

    Build with :meth:`from_table` (the paper's Eqs. 6-7) or
    :func:`mecanum_sim.physics.model.kinematics_from_model` (from the compiled MJCF).
    """

    J1: np.ndarray
    J2: np.ndarray

    @classmethod
    def from_table(cls, wheels: list[WheelGeometry] | tuple[WheelGeometry, ...]) -> ChassisKinematics:
        """Eqs. 6-7 from one :class:`WheelGeometry` per wheel."""
        if len(wheels) != 4:
            raise MecanumSimError(f"A chassis table needs 4 wheels, got {len(wheels)}.")
        J1 = np.array(
            [
                [
                    np.sin(w.alpha + w.beta + w.gamma),
                    -np.cos(w.alpha + w.beta + w.gamma),
                    -w.l * np.cos(w.beta + w.gamma),
                ]
                for w in wheels
            ]
        )
        J2 = np.array([w.r * np.cos(w.gamma) for w in wheels])
        return cls(J1=J1, J2=J2)

    @property
    def wheel_from_body(self) -> np.ndarray:
        """``J2^-1 J1`` (4x3): wheel speeds [rad/s] from a body twist."""
        return self.J1 / self.J2[:, None]

    @property
    def body_from_wheel(self) -> np.ndarray:
        """Eq. 8 without ``R``: ``(J^T J)^-1 J^T`` (3x4), body twist from wheel speeds."""
        return np.linalg.pinv(self.wheel_from_body)

    def wheel_speeds(self, pose_rate_world: np.ndarray, phi: float) -> np.ndarray:
        """Eq. 5: wheel speeds [rad/s] for a world-frame pose rate ``[xd, yd, phid]``."""
        return self.wheel_from_body @ (rotation(phi) @ np.asarray(pose_rate_world, dtype=float))

    def world_rate(self, wheel_speeds: np.ndarray, phi: float) -> np.ndarray:
        """Eq. 8: world-frame pose rate ``[xd, yd, phid]`` from wheel speeds [rad/s]."""
        return rotation(phi).T @ (self.body_from_wheel @ np.asarray(wheel_speeds, dtype=float))

    def jacobian_world_rate(self, wheel_speeds: np.ndarray, phi: float) -> tuple[np.ndarray, np.ndarray]:
        """Partial derivatives of :meth:`world_rate`: (d/dpose (3x3), d/du (3x4)).

        These are the A and B matrices of the paper's Eq. 10.
        """
        twist = self.body_from_wheel @ np.asarray(wheel_speeds, dtype=float)
        c, s = np.cos(phi), np.sin(phi)
        dRT = np.array([[-s, -c, 0.0], [c, -s, 0.0], [0.0, 0.0, 0.0]])
        A = np.zeros((3, 3))
        A[:, 2] = dRT @ twist
        B = rotation(phi).T @ self.body_from_wheel
        return A, B


def paper_table(l: float = 0.291, r: float = 0.127) -> list[WheelGeometry]:
    """The paper's Table 1: alpha = 45, 135, -135, -45 deg, beta = gamma = 0.

    With gamma = 0 this is an omni X-drive (wheels rolling tangentially); the
    paper does not give ``r``, the default is the project's wheel radius.
    """
    return [WheelGeometry(np.deg2rad(a), 0.0, 0.0, l, r) for a in (45.0, 135.0, -135.0, -45.0)]


def default_chassis_table(l: float = 0.291, r: float = 0.127) -> list[WheelGeometry]:
    """The table of this project's Mecanum chassis (axles along chassis y, X rollers).

    Every wheel rolls along chassis +x (alpha + beta = 90 deg) and its rollers'
    driven direction is tangential (alpha + beta + gamma = alpha), so J1 equals
    the paper's and only J2 = r cos(gamma) differs: |cos(gamma)| = cos 45 deg.
    """
    alphas = np.deg2rad([45.0, 135.0, -135.0, -45.0])
    betas = np.pi / 2 - alphas
    return [WheelGeometry(a, b, -b, l, r) for a, b in zip(alphas, betas)]


def integrate_pose(pose: np.ndarray, body_twist: np.ndarray, dt: float) -> np.ndarray:
    """Exact pose after moving with a constant body twist for ``dt`` [s].

    This is the paper's ideal model (Eq. 8 with constant wheel speeds over one
    sampling period) integrated in closed form on SE(2), not by Euler steps.
    """
    x, y, phi = (float(v) for v in pose)
    vx, vy, om = (float(v) for v in body_twist)
    dphi = om * dt
    if abs(dphi) < 1e-9:
        # Second-order series of the closed form below.
        a = dt * (1.0 - dphi * dphi / 6.0)
        b = dt * dphi / 2.0
    else:
        a = np.sin(dphi) / om
        b = (1.0 - np.cos(dphi)) / om
    # Displacement in the start body frame, then rotated to the world.
    dx_b = a * vx - b * vy
    dy_b = b * vx + a * vy
    c, s = np.cos(phi), np.sin(phi)
    return np.array([x + c * dx_b - s * dy_b, y + s * dx_b + c * dy_b, phi + dphi])


def twist_between(pose0: np.ndarray, pose1: np.ndarray, dt: float) -> np.ndarray:
    """The constant body twist that carries ``pose0`` to ``pose1`` in ``dt`` [s].

    Inverse of :func:`integrate_pose` (the SE(2) logarithm divided by ``dt``),
    with the heading change wrapped to [-pi, pi).
    """
    dphi = float(wrap_angle(pose1[2] - pose0[2]))
    c, s = np.cos(pose0[2]), np.sin(pose0[2])
    dx, dy = pose1[0] - pose0[0], pose1[1] - pose0[1]
    dx_b, dy_b = c * dx + s * dy, -s * dx + c * dy
    if abs(dphi) < 1e-9:
        a, b = 1.0 - dphi * dphi / 6.0, dphi / 2.0
    else:
        a, b = np.sin(dphi) / dphi, (1.0 - np.cos(dphi)) / dphi
    # Solve [[a, -b], [b, a]] [vx, vy] dt = [dx_b, dy_b].
    det = a * a + b * b
    vx = (a * dx_b + b * dy_b) / det / dt
    vy = (-b * dx_b + a * dy_b) / det / dt
    return np.array([vx, vy, dphi / dt])
