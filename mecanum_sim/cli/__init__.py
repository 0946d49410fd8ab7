"""The headless ``mecanum-sim`` command: ``rollout``, ``compare``, ``evaluate`` and ``train-anfis``.

One module per command (:mod:`~mecanum_sim.cli.rollout`,
:mod:`~mecanum_sim.cli.compare`, :mod:`~mecanum_sim.cli.train`), each adding
its parser and running it; :mod:`~mecanum_sim.cli.args` holds the shared
argument types and :mod:`~mecanum_sim.cli.report` the output formatting.

Every bad value ends in one line on stderr and exit code 2; a rollout ended by
a physics fault exits with 3 (:data:`~mecanum_sim.cli.args.EXIT_CODES`). Ctrl-C
(exit code 130) and SIGTERM (exit code 143) stop the same way: the interrupt
unwinds the command, so no half-written file and no worker process is left. MuJoCo's
warnings go to stderr only, never into a ``MUJOCO_LOG.TXT`` in the working
directory.

The console script and ``python -m mecanum_sim`` run :func:`run`; tests and
other Python callers call :func:`main`, which returns the exit code.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import NoReturn

from mecanum_sim.cli.args import EXIT_CODES, EXIT_INTERRUPTED, EXIT_TERMINATED, EXIT_USAGE, Parser
from mecanum_sim.errors import MecanumSimError

__all__ = ["PROG", "build_parser", "main", "run"]

#: The command's name in messages.
PROG = "mecanum-sim"


def build_parser() -> Parser:
    """The ``mecanum-sim`` argument parser with its commands."""
    from mecanum_sim import __version__

    # Here, not at import: importing the commands loads the registries, and a Ctrl-C
    # in that time must end in main's one-line message, not a traceback.
    from mecanum_sim.cli import compare, evaluate, rollout, train

    parser = Parser(
        prog=PROG,
        description="Path tracking of a Mecanum chassis in MuJoCo: MPC and ANFIS-MPC (Pang et al. 2021), headless.",
        epilog=EXIT_CODES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(
        dest="command", required=True, parser_class=Parser, metavar="{rollout,compare,evaluate,train-anfis}"
    )
    for command in (rollout, compare, evaluate, train):
        command.add_parser(sub)
    return parser


def _user_errors() -> tuple[type[BaseException], ...]:
    from controllers.anfis import ANFISFormatError
    from controllers.types import ControllerError

    return (MecanumSimError, ControllerError, ANFISFormatError)


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread so that the clean-up of Ctrl-C runs for it too."""


def _raise_terminated(signum, frame) -> None:
    # A second SIGTERM must not interrupt the clean-up the first one started.
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise _Terminated


@contextmanager
def _command_process() -> Iterator[None]:
    """SIGTERM raises :class:`_Terminated`; MuJoCo logs to the console only. Both restored afterwards."""
    import mujoco

    log = mujoco.MjLogConfig.get()
    to_file = log.logto_file
    log.logto_file = False
    log.set()
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
        log.logto_file = to_file
        log.set()


def _interrupt_behind(exc: BaseException | None) -> KeyboardInterrupt | None:
    """The Ctrl-C or SIGTERM behind ``exc``: itself, or the cause of an ImportError.

    An extension module whose initialisation is interrupted (pybind11's
    mujoco, for one) reports ImportError("initialization failed") with the
    interrupt as its cause.
    """
    while exc is not None:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        exc = exc.__cause__ or exc.__context__
    return None


def _name(args: argparse.Namespace | None) -> str:
    """``mecanum-sim <command>`` for messages (just the program before the arguments are parsed)."""
    return f"{PROG} {args.command}" if args is not None else PROG


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command in ``argv`` (default: ``sys.argv[1:]``); returns the exit code."""
    args = None
    try:
        parser = build_parser()  # imports the registries: a Ctrl-C can come this early
        args = parser.parse_args(argv)
        with _command_process():
            return args.run(args)
    except BrokenPipeError:
        # The reader went away (e.g. `| head`): stop quietly like any Unix tool.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except (KeyboardInterrupt, ImportError) as exc:
        interrupt = _interrupt_behind(exc)
        if interrupt is None:
            raise
        what, code = (
            ("terminated", EXIT_TERMINATED) if isinstance(interrupt, _Terminated) else ("interrupted", EXIT_INTERRUPTED)
        )
        store = getattr(args, "store", None)
        kept = f"; the finished runs are kept in the result store {store!r} (continue with --resume)" if store else ""
        print(f"{_name(args)}: {what}; no partial output was written{kept}", file=sys.stderr)
        return code
    except _user_errors() as exc:
        # Project errors and the controllers' ControllerError / ANFISFormatError are
        # problems with what the user gave: one line, exit 2. Anything else is a bug
        # and keeps its traceback.
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"{_name(args)}: error: {msg}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"{_name(args)}: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return EXIT_USAGE


def run() -> NoReturn:
    """The ``mecanum-sim`` command: exit with the code of :func:`main`."""
    sys.exit(main())
