"""Mecanum chassis kinematics: the paper's Eqs. 1-8, from a wheel table or (``physics.model``) from the MJCF.

Pose ``[x, y, phi]`` of the reference point P in the world frame [m, m, rad]; body twist ``[vx, vy, omega]``
[m/s, m/s, rad/s]; wheel speeds ``u`` [rad/s] in the order alpha = 45, 135, -135, -45 deg (FL, RL, RR, FR).
``R(phi)`` is Eq. 2 (world -> body); ``wheel_from_body = J2^-1 J1`` (Eqs. 5-7 without R) and ``body_from_wheel`` its
pseudo-inverse (Eq. 8), the wheel-to-body matrix a controller gets. The table form is Siegwart's Swedish-wheel
constraint (Eq. 3): row ``[sin(a+b+g), -cos(a+b+g), -l cos(b+g)]`` and ``J2 = r cos(g)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.se2 import wrap_angle
from mecanum_sim.errors import MecanumSimError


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
        gamma: Angle between the driven (roller-axis) and the rolling direction [rad] (omni 0, Mecanum +-45 deg).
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
    """Rolling constraints J1 (n x 3) and diag J2 (n,), from :meth:`from_table` or ``kinematics_from_model``."""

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


def paper_table(l: float = 0.291, r: float = 0.127) -> list[WheelGeometry]:
    """The paper's Table 1 (alpha = 45, 135, -135, -45 deg, beta = gamma = 0: an omni X-drive); ``r`` is ours."""
    return [WheelGeometry(np.deg2rad(a), 0.0, 0.0, l, r) for a in (45.0, 135.0, -135.0, -45.0)]


def default_chassis_table(l: float = 0.291, r: float = 0.127) -> list[WheelGeometry]:
    """This project's Mecanum chassis: rolling along +x, rollers driving tangentially (J1 the paper's, J2 r cos 45)."""
    alphas = np.deg2rad([45.0, 135.0, -135.0, -45.0])
    betas = np.pi / 2 - alphas
    return [WheelGeometry(a, b, -b, l, r) for a, b in zip(alphas, betas)]


def integrate_pose(pose: np.ndarray, body_twist: np.ndarray, dt: float) -> np.ndarray:
    """Exact pose after a constant body twist for ``dt`` [s]: the ideal model (Eq. 8) in closed form on SE(2)."""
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
    """The constant body twist carrying ``pose0`` to ``pose1`` in ``dt`` [s] (inverse of :func:`integrate_pose`)."""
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
