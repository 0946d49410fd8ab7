"""Preview-point baseline: drive straight at a reference sample a little ahead.

``nu_k = gain R(phi) (zeta_r,j - zeta_k) / ((1 + lookahead) T)`` with ``j = min(k + 1 + lookahead, K - 1)``: with
``gain = 1`` it reaches sample j in 1 + lookahead periods on the ideal model (``lookahead = 0`` is deadbeat, a longer
one cuts corners). :data:`TUNABLE`'s ``lookahead`` counts samples, so its range assumes T = 0.5 s.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from controllers import paper
from controllers.baseline import ReferenceTracker, check_gain
from controllers.se2 import body_frame_error
from controllers.types import BasicStep, ControllerConfigError

#: Search ranges ``keyword: (low, high, log)`` for a tuner; integer bounds mark an integer parameter.
TUNABLE: dict[str, tuple[float, float, bool]] = {
    "gain": (0.1, 1.5, False),
    "lookahead": (0, 10, False),
}


class PreviewPointController(ReferenceTracker):
    """Commands the constant twist that would reach a reference sample ahead on the ideal model.

    Args:
        wheel_to_body, control_period_s, u_max: As :class:`~controllers.pid.PIDController`.
        gain: Factor on the twist towards the preview point [-], >= 0.
        lookahead: Samples beyond k + 1 the preview point lies ahead, an integer >= 0.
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
