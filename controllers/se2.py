"""Planar pose arithmetic shared by the controllers and the simulator: angles, the paper's errors, chords.

A pose is ``[x, y, phi]`` [m, m, rad] in the world frame; ``R(phi)`` is the paper's Eq. 2 (world -> body).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def wrap_angle(angle: Any) -> Any:
    """An angle or array of angles [rad] wrapped to [-pi, pi) (a Python float stays a float, same bits)."""
    if type(angle) is float:
        return (angle + math.pi) % math.tau - math.pi
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def tracking_errors(pose: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """``(|p_ref - p| [m], wrap(phi_ref - phi) [rad])``: the paper's Eq. 29 errors before scaling."""
    distance = math.hypot(reference[0] - pose[0], reference[1] - pose[1])
    heading = wrap_angle(reference[2] - pose[2])
    return float(distance), float(heading)


def chord_deltas(reference_poses: np.ndarray) -> np.ndarray:
    """``d[l] = zeta_r,l+1 - zeta_r,l`` (heading wrapped) for (K, 3) reference poses; the last row is zero."""
    d = np.zeros_like(reference_poses)
    d[:-1] = reference_poses[1:] - reference_poses[:-1]
    d[:, 2] = wrap_angle(d[:, 2])
    return d


def chord_twists(reference_poses: np.ndarray, period_s: float) -> np.ndarray:
    """Body twists ``R(phi_r,l) d[l] / T`` [m/s, m/s, rad/s], (K, 3), that carry each sample to the next in one period.

    Held over a period on the ideal model (Eq. 8) this moves along the chord, so ``pinv(M)`` of it is the wheel
    input that makes the sampled reference a trajectory of the discrete model.
    """
    d = chord_deltas(reference_poses)
    c, s = np.cos(reference_poses[:, 2]), np.sin(reference_poses[:, 2])
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=1) / period_s


def body_frame_error(pose: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``R(phi) (target - pose)`` [m, m, rad], (3,), the heading difference wrapped."""
    dx, dy = float(target[0]) - float(pose[0]), float(target[1]) - float(pose[1])
    c, s = math.cos(float(pose[2])), math.sin(float(pose[2]))
    return np.array([c * dx + s * dy, -s * dx + c * dy, wrap_angle(float(target[2]) - float(pose[2]))])
