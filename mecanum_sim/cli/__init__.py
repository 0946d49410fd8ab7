"""The headless ``mecanum-sim`` command: rollout, compare, verdicts, evaluate, tune and train-anfis.

One module per command (:mod:`~mecanum_sim.cli.rollout`, :mod:`~mecanum_sim.cli.compare`,
:mod:`~mecanum_sim.cli.verdicts`, :mod:`~mecanum_sim.cli.tune`, :mod:`~mecanum_sim.cli.train`), each adding
its parser and running it; :mod:`~mecanum_sim.cli.args` holds the shared
argument types and :mod:`~mecanum_sim.cli.report` the output formatting.

Every bad value ends in one line on stderr and exit code 2; a rollout ended by
a physics fault exits with 3 (:data:`~mecanum_sim.cli.args.EXIT_CODES`). Ctrl-C
(exit code 130) and SIGTERM (exit code 143) stop the same way, in one line from
the console script's first instant (:mod:`mecanum_sim_launch`): the interrupt
unwinds the command, so no half-written file and no worker process is left. A
closed stdout (``| head -0``, ``>&-``) ends quietly. No output overwrites an
input or another output (:func:`mecanum_sim.io.files.protect_files`); an output
folder option (``--out-dir``, ``--record``, ``--figures``) is created if
missing, an output file's folder must exist. MuJoCo's warnings go to
stderr only, never into a ``MUJOCO_LOG.TXT`` in the working directory.

The console script runs :func:`mecanum_sim_launch.run`, ``python -m mecanum_sim``
runs :func:`run`; both call :func:`main`, which returns the exit code (as it does
for tests and other Python callers).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import NoReturn

from mecanum_sim.cli.args import EXIT_CODES, EXIT_USAGE, EXIT_WORKER_DIED, Parser
from mecanum_sim.errors import MecanumSimError
from mecanum_sim_launch import interrupt_behind, raise_terminated, stopped

__all__ = ["PROG", "build_parser", "main", "run"]

#: The command's name in messages.
PROG = "mecanum-sim"


def build_parser() -> Parser:
    """The ``mecanum-sim`` argument parser with its commands."""
    from mecanum_sim import __version__

    # Here, not at import: importing the commands loads the registries, and a Ctrl-C
    # in that time must end in main's one-line message, not a traceback.
    from mecanum_sim.cli import compare, evaluate, rollout, train, tune, verdicts

    parser = Parser(
        prog=PROG,
        description="Path tracking of a Mecanum chassis in MuJoCo: MPC and ANFIS-MPC (Pang et al. 2021), headless.",
        epilog=EXIT_CODES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(
        dest="command",
        required=True,
        parser_class=Parser,
        metavar="{rollout,compare,evaluate,train-anfis,tune,verdicts}",
    )
    for command in (rollout, compare, evaluate, train, tune, verdicts):
        command.add_parser(sub)
    return parser


def _user_errors() -> tuple[type[BaseException], ...]:
    from controllers.anfis import ANFISFormatError
    from controllers.types import ControllerError

    return (MecanumSimError, ControllerError, ANFISFormatError)


@contextmanager
def _sigterm_raises() -> Iterator[None]:
    """SIGTERM raises :class:`~mecanum_sim_launch.Terminated` in the block (restored afterwards)."""
    previous = signal.signal(signal.SIGTERM, raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def _mujoco_logs_to_console() -> Iterator[None]:
    """MuJoCo logs to the console only, never to ``MUJOCO_LOG.TXT`` (restored afterwards)."""
    import mujoco

    log = mujoco.MjLogConfig.get()
    to_file = log.logto_file
    log.logto_file = False
    log.set()
    try:
        yield
    finally:
        log.logto_file = to_file
        log.set()


def _closed_streams_to_devnull() -> None:
    """A closed stdin, stdout or stderr (``>&-``) becomes os.devnull: nothing to print to is not an error.

    The file descriptor is reopened too, so that no file the command opens
    later takes number 1 and receives what a C library prints.
    """
    for fd, name, mode in ((0, "stdin", "r"), (1, "stdout", "w"), (2, "stderr", "w")):
        try:
            os.fstat(fd)
        except OSError:
            devnull = os.open(os.devnull, os.O_RDWR)
            if devnull != fd:
                os.dup2(devnull, fd)
                os.close(devnull)
        if getattr(sys, name) is None:
            setattr(sys, name, open(os.devnull, mode))  # noqa: SIM115  (the process's stream from now on)


def _name(args: argparse.Namespace | None) -> str:
    """``mecanum-sim <command>`` for messages (just the program before the arguments are parsed)."""
    return f"{PROG} {args.command}" if args is not None else PROG


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command in ``argv`` (default: ``sys.argv[1:]``); returns the exit code."""
    from mecanum_sim.runs.engine.base import WorkerDied

    _closed_streams_to_devnull()
    args = None
    try:
        with _sigterm_raises():
            parser = build_parser()  # imports the registries: a Ctrl-C can come this early
            args = parser.parse_args(argv)
            with _mujoco_logs_to_console():
                return args.run(args)
    except BrokenPipeError:
        # The reader went away (e.g. `| head`): stop quietly like any Unix tool.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except (KeyboardInterrupt, ImportError) as exc:
        interrupt = interrupt_behind(exc)
        if interrupt is None:
            raise
        store = getattr(args, "store", None)
        kept = f"; the finished runs are kept in the result store {store!r} (continue with --resume)" if store else ""
        return stopped(_name(args), interrupt, kept)
    except WorkerDied as exc:
        print(f"{_name(args)}: error: {exc}", file=sys.stderr)
        return EXIT_WORKER_DIED
    except _user_errors() as exc:
        # Project errors and the controllers' ControllerError / ANFISFormatError are
        # problems with what the user gave: one line, exit 2. Anything else is a bug
        # and keeps its traceback.
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"{_name(args)}: error: {msg}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        interrupt = interrupt_behind(exc)
        if interrupt is not None:
            return stopped(_name(args), interrupt)
        print(f"{_name(args)}: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:  # an interrupt inside an import can surface as another error; else a bug
        interrupt = interrupt_behind(exc)
        if interrupt is None:
            raise
        return stopped(_name(args), interrupt)


def run() -> NoReturn:
    """The ``mecanum-sim`` command: exit with the code of :func:`main`."""
    sys.exit(main())
