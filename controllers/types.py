"""Types every controller shares: the error classes, the step report and the controller protocol.

``controllers`` never imports ``mecanum_sim``, so it cannot use
``mecanum_sim.errors``; these mirror them. Like ``MecanumSimError`` they derive
from ``ValueError``, so a caller that catches bad values catches them too, and
every message says what was wrong and what would have been valid.

:class:`StepReport` is what every controller's ``step`` returns (the MPC's,
the ANFIS-MPC's and the feed-forward's reports all have these fields), and
:class:`Controller` what a rollout needs of a controller, so a runner reads
fields and attributes instead of guessing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["ControllerError", "ControllerConfigError", "StepReport", "BasicStep", "Controller"]


class ControllerError(ValueError):
    """Base class of every error a controller raises for bad input or misuse."""


class ControllerConfigError(ControllerError):
    """A controller parameter, matrix, data array or reference has an invalid value or shape."""


@runtime_checkable
class StepReport(Protocol):
    """The fields every controller step report has.

    Attributes:
        u: Wheel-speed command to apply for the next control period [rad/s], (n_wheels,).
        q: Weight ratio q of Q_i = diag(q, q, 1) used (paper Eq. 30), NaN for
            a controller without one.
        ok: False when the controller could not compute a new command (e.g.
            the QP solver failed) and held a safe one instead.
        status: Solver status text, or what the controller did instead.
        iterations: Solver iterations of the step (0 without a solver).
        solve_time_s: Solver time of the step [s] (0 without a solver).
        predicted_poses: Poses the controller predicts for the next steps
            [m, m, rad], (N, 3), or None if it makes no prediction.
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
    """What a rollout needs of a path-tracking controller.

    Attributes:
        name: Short name of the controller kind (``"mpc"``, ``"anfis-mpc"``, ...).
        control_period_s: Period T the controller was built for [s]; ``step``
            is called once per period.
    """

    name: str
    control_period_s: float

    def reset(self, reference_poses: np.ndarray) -> None:
        """Start an episode along the reference sampled at the control period, (K, 3) [m, m, rad]."""

    def step(self, k: int, pose: np.ndarray) -> StepReport:
        """The command for step ``k`` (time k T) from the measured pose [x, y, phi] [m, m, rad]."""


@dataclass(frozen=True)
class BasicStep:
    """A :class:`StepReport` for controllers without a solver (baselines, learned policies).

    Attributes:
        u: Wheel-speed command [rad/s], (n_wheels,).
        status: What the controller did.
    """

    u: np.ndarray
    status: str = "ok"
    q: float = float("nan")
    ok: bool = True
    iterations: int = 0
    solve_time_s: float = 0.0
    predicted_poses: np.ndarray | None = field(default=None, repr=False)
