"""OSQP, set up once on the condensed QP's fixed sparsity pattern (upper-triangular P, sorted CSC) and then only
updated by values.

OSQP 1.x prints through ``sys.stdout`` even with ``verbose=False`` (polishing notes, interrupts, factorisation
errors); every call runs inside :class:`OSQPOutput`, so none of it reaches a caller's stdout (maybe a JSON document).
"""

from __future__ import annotations

import io
import sys

import numpy as np
import osqp

from controllers.mpc.layout import QPLayout

#: OSQP statuses whose solution the controller uses.
STATUS_OK = (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE)

#: OSQP's status after it caught SIGINT during a solve (it then returns instead of raising).
STATUS_INTERRUPTED = osqp.SolverStatus.OSQP_SIGINT


class OSQPOutput:
    """A context in which ``sys.stdout`` collects what OSQP prints: ``with output: solver.solve()``, then ``take()``."""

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
    """An OSQP object on the layout's pattern with placeholder values (every step overwrites them)."""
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
    """The ADMM step size OSQP uses now (a replay needs it).

    OSQP 1.x's wrapper has no accessor: ``info.rho_estimate`` is a fresh estimate, ``settings`` the setup values; the
    value in use is in the extension solver's settings.
    """
    return float(solver._solver.get_settings().rho)
