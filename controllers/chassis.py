"""The controllers' whole view of a chassis: the 3 x n matrix M with body twist = M u (paper Eq. 8)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from controllers.types import ControllerConfigError


def wheel_to_body_matrix(wheel_to_body: ArrayLike) -> np.ndarray:
    """M as a float (3, n) array; ControllerConfigError unless it is finite, n >= 3 and of rank 3."""
    M = np.asarray(wheel_to_body, dtype=float)
    if M.ndim != 2 or M.shape[0] != 3 or M.shape[1] < 3 or not np.all(np.isfinite(M)):
        raise ControllerConfigError(
            f"wheel_to_body must be a finite 3 x n matrix with n >= 3 wheels (body twist = M u), got shape {M.shape}"
        )
    if np.linalg.matrix_rank(M) < 3:
        raise ControllerConfigError("wheel_to_body must have rank 3 (the chassis must be omni-directional)")
    return M
