"""The zero-action baseline: every wheel commanded to stand still.

A lower bound for any tracking controller and a trivial policy a task's
``reward_threshold`` must exclude.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from controllers import paper

__all__ = ["ZeroController", "ZeroStep"]


@dataclass(frozen=True)
class ZeroStep:
    """The report of a zero step (the :class:`~controllers.types.StepReport` fields)."""

    u: np.ndarray
    q: float = float("nan")
    ok: bool = True
    status: str = "zero"
    iterations: int = 0
    solve_time_s: float = 0.0
    predicted_poses: np.ndarray | None = field(default=None, repr=False)


class ZeroController:
    """Commands 0 rad/s to every wheel.

    Args:
        n_wheels: Number of wheels.
        control_period_s: Control period T [s].
    """

    name = "zero"

    def __init__(self, n_wheels: int, control_period_s: float = paper.CONTROL_PERIOD_S) -> None:
        self.n_wheels = int(n_wheels)
        self.control_period_s = float(control_period_s)

    def reset(self, reference_poses) -> None:
        """Nothing to prepare."""

    def step(self, k: int, pose=None) -> ZeroStep:
        return ZeroStep(np.zeros(self.n_wheels))
