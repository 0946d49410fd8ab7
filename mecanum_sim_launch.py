"""The ``mecanum-sim`` console script: Ctrl-C and SIGTERM end in one line from its first instant.

Importing :mod:`mecanum_sim` takes a while (numpy, Gymnasium, MuJoCo, the task
suite), and an interrupt inside an import would print a traceback. This module
imports nothing heavy: :func:`run` turns SIGTERM into an exception first, then
imports and runs :func:`mecanum_sim.cli.main`, which handles both signals from
there on with the same helpers (:func:`interrupt_behind`, :func:`stopped`).
"""

from __future__ import annotations

import signal
import sys

__all__ = [
    "EXIT_INTERRUPTED",
    "EXIT_TERMINATED",
    "Terminated",
    "interrupt_behind",
    "raise_terminated",
    "run",
    "stopped",
]

#: Exit code after Ctrl-C (128 + SIGINT).
EXIT_INTERRUPTED = 130
#: Exit code after SIGTERM (128 + SIGTERM).
EXIT_TERMINATED = 143


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that the clean-up of Ctrl-C runs for it too."""


#: The signals received so far (an interrupt inside C code can surface as a plain ImportError).
_received: list[int] = []


def raise_terminated(signum, frame) -> None:
    """SIGTERM handler: raise :class:`Terminated` (a second SIGTERM must not interrupt the clean-up of the first)."""
    _received.append(signal.SIGTERM)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise Terminated


def _raise_interrupt(signum, frame) -> None:
    _received.append(signal.SIGINT)
    raise KeyboardInterrupt


def interrupt_behind(exc: BaseException | None) -> KeyboardInterrupt | None:
    """The Ctrl-C or SIGTERM behind ``exc``: itself, its cause, or the last signal received.

    An import that is interrupted can report another error: an ImportError with
    the interrupt as its cause (pybind11's mujoco) or without it (numpy
    importing datetime through a capsule), even a TypeError; the signal
    handlers of :func:`run` remember what arrived.
    """
    while exc is not None:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        exc = exc.__cause__ or exc.__context__
    if _received:
        return Terminated() if _received[-1] == signal.SIGTERM else KeyboardInterrupt()
    return None


def stopped(name: str, interrupt: KeyboardInterrupt, kept: str = "") -> int:
    """Say in one line on stderr that ``name`` was interrupted or terminated; returns the exit code."""
    terminated = isinstance(interrupt, Terminated)
    what, code = ("terminated", EXIT_TERMINATED) if terminated else ("interrupted", EXIT_INTERRUPTED)
    print(f"{name}: {what}; no partial output was written{kept}", file=sys.stderr)
    return code


def run() -> None:
    """The console script: :func:`mecanum_sim.cli.main`, with Ctrl-C and SIGTERM handled before its import."""
    signal.signal(signal.SIGTERM, raise_terminated)
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # not when started ignoring it (nohup)
        signal.signal(signal.SIGINT, _raise_interrupt)
    try:
        from mecanum_sim.cli import main

        code = main()
    except (KeyboardInterrupt, Exception) as exc:  # an interrupt inside an import can surface as any error
        interrupt = interrupt_behind(exc)
        if interrupt is None:
            raise
        code = stopped("mecanum-sim", interrupt)
    sys.exit(code)
