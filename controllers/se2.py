"""Planar pose helpers shared by the controllers and the simulator: angles, the paper's errors, chords.

A pose is ``[x, y, phi]`` [m, m, rad] in the world frame. ``mecanum_sim``
imports these too (``mecanum_sim.physics.kinematics.wrap_angle`` is
:func:`wrap_angle`), so the controllers and the environment measure errors and
headings with the same arithmetic.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["wrap_angle", "tracking_errors", "chord_deltas", "chord_twists", "body_frame_error"]


def wrap_angle(angle: Any) -> Any:
    """Wrap an angle or an array of angles [rad] to [-pi, pi).

    A Python float is wrapped in Python floats (the MPC's per-step path, no
    numpy dispatch); anything else through numpy, returning a numpy scalar or
    array. Both give the same bits for the same value.
    """
    if type(angle) is float:
        return (angle + math.pi) % math.tau - math.pi
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def tracking_errors(pose: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """Distance and heading error of a pose against its reference (the paper's Eq. 29 before scaling).

    Args:
        pose: Measured pose [x, y, phi] [m, m, rad], (3,).
        reference: Reference pose [x, y, phi] [m, m, rad], (3,).

    Returns:
        ``(distance, heading)``: the distance |p_ref - p| [m] and the heading
        error wrap(phi_ref - phi) [rad], signed, in [-pi, pi).
    """
    distance = math.hypot(reference[0] - pose[0], reference[1] - pose[1])
    heading = wrap_angle(reference[2] - pose[2])
    return float(distance), float(heading)


def chord_deltas(reference_poses: np.ndarray) -> np.ndarray:
    """World-frame differences from each reference sample to the next, the last one held.

    Args:
        reference_poses: Reference poses [x, y, phi] [m, m, rad], (K, 3).

    Returns:
        ``d`` (K, 3) with ``d[l] = zeta_r,l+1 - zeta_r,l`` (heading difference
        wrapped, so a reference crossing +-pi turns the short way) and
        ``d[K-1] = 0``.
    """
    d = np.zeros_like(reference_poses)
    d[:-1] = reference_poses[1:] - reference_poses[:-1]
    d[:, 2] = wrap_angle(d[:, 2])
    return d


def chord_twists(reference_poses: np.ndarray, period_s: float) -> np.ndarray:
    """Body twists that carry each reference sample to the next in one control period (the chord).

    ``R(phi_r,l) (zeta_r,l+1 - zeta_r,l) / T`` with ``R`` the paper's Eq. 2
    (world -> body). Held constant over a period on the ideal model (Eq. 8),
    it moves the reference point along the chord, so ``pinv(M)`` of it is the
    wheel input that makes the sampled reference a trajectory of the discrete
    model. At T = 0.5 s the instantaneous reference velocity instead leaves a
    steady lag on curved paths.

    Args:
        reference_poses: Reference poses [x, y, phi] [m, m, rad], (K, 3).
        period_s: Control period T between the samples [s].

    Returns:
        Body twists [m/s, m/s, rad/s], (K, 3); the last row is zero (the last
        sample held).
    """
    d = chord_deltas(reference_poses)
    c, s = np.cos(reference_poses[:, 2]), np.sin(reference_poses[:, 2])
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=1) / period_s


def body_frame_error(pose: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The error from a pose to a target expressed in the pose's body frame.

    ``R(phi) (target - pose)`` with ``R`` the paper's Eq. 2 (world -> body)
    and the heading difference wrapped.

    Args:
        pose: Pose [x, y, phi] [m, m, rad], (3,).
        target: Target pose [x, y, phi] [m, m, rad], (3,).

    Returns:
        ``[e_x, e_y, e_phi]`` [m, m, rad], (3,), e_phi in [-pi, pi).
    """
    dx, dy = float(target[0]) - float(pose[0]), float(target[1]) - float(pose[1])
    c, s = math.cos(float(pose[2])), math.sin(float(pose[2]))
    return np.array([c * dx + s * dy, -s * dx + c * dy, wrap_angle(float(target[2]) - float(pose[2]))])
