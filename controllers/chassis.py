"""The controllers' whole view of a chassis: its 3 x n wheel-to-body matrix.

``M`` maps the n wheel speeds u [rad/s] to the body twist [v_x, v_y, omega]
[m/s, m/s, rad/s] (paper Eqs. 3-8, ``body twist = pinv(J) u``). The number of
wheels is the number of its columns; nothing else about the robot is assumed.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from controllers.types import ControllerConfigError

__all__ = ["wheel_to_body_matrix"]


def wheel_to_body_matrix(wheel_to_body: ArrayLike) -> np.ndarray:
    """The wheel-to-body matrix as a float array, checked.

    Args:
        wheel_to_body: The 3 x n matrix M, body twist = M u.

    Returns:
        M as a float64 array of shape (3, n).

    Raises:
        ControllerConfigError: If M is not a finite 3 x n matrix with n >= 3,
            or has rank < 3 (the chassis could not move in every direction).
    """
    M = np.asarray(wheel_to_body, dtype=float)
    if M.ndim != 2 or M.shape[0] != 3 or M.shape[1] < 3 or not np.all(np.isfinite(M)):
        raise ControllerConfigError(
            f"wheel_to_body must be a finite 3 x n matrix with n >= 3 wheels (body twist = M u), got shape {M.shape}"
        )
    if np.linalg.matrix_rank(M) < 3:
        raise ControllerConfigError("wheel_to_body must have rank 3 (the chassis must be omni-directional)")
    return M
