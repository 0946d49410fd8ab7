"""What every controller shares: its errors (``ValueError`` subclasses, like ``mecanum_sim.errors``), the step report
and the controller protocol a rollout relies on."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


class ControllerError(ValueError):
    """Base class of every error a controller raises for bad input or misuse."""


class ControllerConfigError(ControllerError):
    """A controller parameter, matrix, data array or reference has an invalid value or shape."""


@runtime_checkable
class StepReport(Protocol):
    """The fields of every controller step report.

    Attributes:
        u: Wheel-speed command for the next control period [rad/s], (n_wheels,).
        q: Weight ratio q of Q_i = diag(q, q, 1) (paper Eq. 30), NaN without one.
        ok: False when the controller held a safe command instead of a new one (e.g. the QP failed).
        status: Solver status text, or what the controller did instead.
        iterations: Solver iterations (0 without a solver).
        solve_time_s: Solver time [s] (0 without a solver).
        predicted_poses: Predicted poses [m, m, rad], (N, 3), or None.
    """

    u: np.ndarray
    q: float
    ok: bool
    status: str
    iterations: int
    solve_time_s: float
    predicted_poses: np.ndarray | None


@runtime_checkable
class Controller(Protocol):
    """What a rollout needs of a path-tracking controller: a name, its period T [s], ``reset`` and ``step``."""

    name: str
    control_period_s: float

    def reset(self, reference_poses: np.ndarray) -> None:
        """Start an episode along the reference sampled at the control period, (K, 3) [m, m, rad]."""

    def step(self, k: int, pose: np.ndarray) -> StepReport:
        """The command for step ``k`` (time k T) from the measured pose [x, y, phi] [m, m, rad]."""


@dataclass(frozen=True)
class BasicStep:
    """A :class:`StepReport` of a controller without a solver: the command and what the controller did."""

    u: np.ndarray
    status: str = "ok"
    q: float = float("nan")
    ok: bool = True
    iterations: int = 0
    solve_time_s: float = 0.0
    predicted_poses: np.ndarray | None = field(default=None, repr=False)
