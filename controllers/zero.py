"""The zero-action baseline: every wheel commanded to stand still (a bound a task's reward threshold must exclude)."""

from __future__ import annotations

import numpy as np

from controllers import paper
from controllers.types import BasicStep


class ZeroController:
    """Commands 0 rad/s to each of ``n_wheels`` wheels every control period T [s]."""

    name = "zero"

    def __init__(self, n_wheels: int, control_period_s: float = paper.CONTROL_PERIOD_S) -> None:
        self.n_wheels = int(n_wheels)
        self.control_period_s = float(control_period_s)

    def reset(self, reference_poses) -> None:
        """Nothing to prepare."""

    def step(self, k: int, pose=None) -> BasicStep:
        return BasicStep(np.zeros(self.n_wheels), status="zero")
