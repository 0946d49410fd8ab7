"""Open-loop chord feed-forward: the baseline that shows what slip does without feedback.

``u_k = clip(pinv(M) R(phi_r,k) (zeta_r,k+1 - zeta_r,k) / T, +-u_max)`` (:func:`controllers.se2.chord_twists`), the
input the MPC linearises about; the measured pose is ignored, so every error is the start offset plus the physics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from controllers.baseline import ReferenceTracker
from controllers.se2 import chord_twists
from controllers.types import BasicStep


@dataclass(frozen=True)
class FeedForwardStep(BasicStep):
    """One feed-forward step: the clipped command, status ``"open_loop"``, no solver, no prediction."""

    status: str = "open_loop"


class FeedForwardController(ReferenceTracker):
    """Chord feed-forward of the reference through the pseudo-inverse kinematics (arguments as ReferenceTracker)."""

    name = "feedforward"

    def reset(self, reference_poses: ArrayLike) -> None:
        """Start along a reference sampled at the control period, (K >= 2, 3) [m, m, rad]."""
        super().reset(reference_poses)
        self._twists = chord_twists(self._ref, self.control_period_s)

    def step(self, k: int, pose: ArrayLike | None = None) -> FeedForwardStep:
        """The chord input from reference sample k to k+1, 0 <= k < K - 1; ``pose`` is ignored."""
        self._check_index(k)
        return FeedForwardStep(np.clip(self._pinv @ self._twists[k], -self.u_max, self.u_max))
