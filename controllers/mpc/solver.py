"""OSQP, set up once on the condensed QP's fixed sparsity pattern and then only updated by values.

The matrices handed to OSQP are upper-triangular (P) and CSC with sorted
indices, the form OSQP's Python wrapper passes through unchanged, so every
explicitly stored zero stays in the pattern and the per-step value updates
(whose length :class:`~controllers.mpc.MPCController` checks) always match it.

OSQP 1.x's Python build prints through ``sys.stdout`` even with
``verbose=False``: "Polishing not needed ..." whenever polishing finds no
active constraint, "Solver interrupted" on Ctrl-C, and factorisation errors.
Every OSQP call of this package runs inside :class:`OSQPOutput`, so none of it
reaches a caller's stdout (which may be a JSON document).
"""

from __future__ import annotations

import io
import sys

import numpy as np
import osqp

from controllers.mpc.layout import QPLayout

__all__ = ["STATUS_OK", "STATUS_INTERRUPTED", "OSQPOutput", "setup_solver", "admm_step_size"]

#: OSQP statuses whose solution the controller uses.
STATUS_OK = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)

#: OSQP's status after it caught SIGINT during a solve (it then returns instead of raising).
STATUS_INTERRUPTED = osqp.SolverStatus.OSQP_SIGINT


class OSQPOutput:
    """A context in which ``sys.stdout`` is a buffer that collects what OSQP prints.

    Use: ``with output: solver.solve(...)``, then :meth:`take` for the text.
    """

    __slots__ = ("_buffer", "_saved")

    def __init__(self) -> None:
        self._buffer = io.StringIO()
        self._saved = None

    def __enter__(self) -> OSQPOutput:
        self._saved = sys.stdout
        sys.stdout = self._buffer
        return self

    def __exit__(self, *exc_info) -> None:
        sys.stdout = self._saved
        self._saved = None

    def take(self) -> str:
        """What OSQP printed since the last call, on one line ("" if nothing)."""
        if not self._buffer.tell():
            return ""
        text = " ".join(self._buffer.getvalue().split())
        self._buffer.seek(0)
        self._buffer.truncate()
        return text


def setup_solver(layout: QPLayout, settings: dict, output: OSQPOutput) -> osqp.OSQP:
    """An OSQP object on the layout's pattern with placeholder values (every step overwrites them).

    Args:
        layout: The QP's index structure.
        settings: OSQP settings (:meth:`~controllers.mpc.MPCConfig.osqp_settings`).
        output: Where OSQP's messages go.
    """
    p_init = layout.p_base.copy()  # any positive definite values on the pattern
    p_init[layout.p_diag] += 1.0
    p_init[-1] += 1.0
    solver = osqp.OSQP()
    with output:
        solver.setup(
            layout.hessian(p_init),
            np.zeros(layout.n),
            layout.constraints(layout.a_base.copy()),
            np.full(layout.m, -1.0),
            np.full(layout.m, 1.0),
            **settings,
        )
    output.take()
    return solver


def admm_step_size(solver: osqp.OSQP) -> float:
    """The ADMM step size OSQP uses now, after the adaptive updates of its last solve.

    A replay (:meth:`~controllers.mpc.MPCController.restore`) needs it. OSQP
    1.x's Python wrapper has no accessor for it: ``info.rho_estimate`` is a
    fresh estimate computed after the last iteration, not the value in use,
    and the wrapper's ``settings`` are the values given at setup. The value in
    use is in the settings of the wrapper's extension solver, read here and
    nowhere else.
    """
    return float(solver._solver.get_settings().rho)
