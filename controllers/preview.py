"""Preview-point baseline: drive straight at a reference sample a little ahead.

At step k the command held over [kT, (k+1)T] is the body twist
``nu_k = gain R(phi) (zeta_r,j - zeta_k) / ((1 + lookahead) T)`` with
``j = min(k + 1 + lookahead, K - 1)`` (the last sample held), ``R`` the
paper's Eq. 2 and the heading difference wrapped: with ``gain = 1`` it reaches
sample j in 1 + lookahead periods on the ideal model, so ``lookahead = 0`` is
deadbeat and a longer lookahead cuts corners. There is no feed-forward beyond
that. ``nu_k`` becomes wheel speeds through ``pinv(M)``, scaled uniformly into
+-u_max. :data:`TUNABLE` holds the tuner's ranges: ``gain`` is dimensionless
and T-independent; ``lookahead`` counts samples (integer bounds), so its
range assumes T = 0.5 s (0-5 s ahead) and means ten times less time at T = 0.05 s.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from controllers import paper
from controllers.baseline import ReferenceTracker, check_gain
from controllers.se2 import body_frame_error
from controllers.types import BasicStep, ControllerConfigError

__all__ = ["PreviewPointController", "TUNABLE"]

#: Search ranges ``keyword: (low, high, log)`` for a tuner; integer bounds mark an integer parameter.
TUNABLE: dict[str, tuple[float, float, bool]] = {
    "gain": (0.1, 1.5, False),
    "lookahead": (0, 10, False),
}


class PreviewPointController(ReferenceTracker):
    """Commands the constant twist that would reach a reference sample ahead on the ideal model.

    Args:
        wheel_to_body: The 3 x n matrix M mapping the n wheel speeds [rad/s] to the body twist.
        control_period_s: Control period T between reference rows [s].
        u_max: Wheel-speed limit [rad/s]; the command is scaled uniformly into +-u_max.
        gain: Factor on the twist towards the preview point [-], >= 0.
        lookahead: Samples beyond k + 1 the preview point lies ahead, an integer >= 0.

    Raises:
        ControllerConfigError: If ``gain`` is not a finite number >= 0, ``lookahead``
            not an integer >= 0, or M, T or u_max is invalid.
    """

    name = "preview"

    def __init__(
        self,
        wheel_to_body: ArrayLike,
        control_period_s: float = paper.CONTROL_PERIOD_S,
        u_max: float = paper.WHEEL_SPEED_LIMIT_RAD_S,
        *,
        gain: float = 1.0,
        lookahead: int = 0,
    ) -> None:
        super().__init__(wheel_to_body, control_period_s, u_max)
        self.gain = check_gain("gain", gain)
        if isinstance(lookahead, bool) or not isinstance(lookahead, (int, np.integer)) or lookahead < 0:
            raise ControllerConfigError(f"lookahead must be an integer >= 0 (samples), got {lookahead!r}")
        self.lookahead = int(lookahead)

    def step(self, k: int, pose: ArrayLike) -> BasicStep:
        """The command for step k (time kT), 0 <= k < K - 1, from the measured pose [x, y, phi] [m, m, rad]."""
        ref, p = self._checked(k, pose)
        target = ref[min(k + 1 + self.lookahead, ref.shape[0] - 1)]
        horizon_s = (1 + self.lookahead) * self.control_period_s
        return self._command(self.gain * body_frame_error(p, target) / horizon_s)
