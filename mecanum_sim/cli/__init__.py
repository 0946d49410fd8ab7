"""The headless ``mecanum-sim`` command: ``rollout``, ``compare`` and ``train-anfis``.

One module per command (:mod:`~mecanum_sim.cli.rollout`,
:mod:`~mecanum_sim.cli.compare`, :mod:`~mecanum_sim.cli.train`), each adding
its parser and running it; :mod:`~mecanum_sim.cli.args` holds the shared
argument types and :mod:`~mecanum_sim.cli.report` the output formatting.

Every bad value ends in one line on stderr and exit code 2; Ctrl-C stops
with exit code 130 and never leaves a half-written recording or model file.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

from mecanum_sim.cli import compare, rollout, train
from mecanum_sim.cli.args import EXIT_INTERRUPTED, EXIT_USAGE, Parser
from mecanum_sim.errors import MecanumSimError

__all__ = ["build_parser", "main"]


def build_parser() -> Parser:
    """The ``mecanum-sim`` argument parser with its three commands."""
    parser = Parser(prog="mecanum-sim", description="Path tracking of a Mecanum chassis in MuJoCo: MPC and ANFIS-MPC (Pang et al. 2021), headless.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser, metavar="{rollout,compare,train-anfis}")
    for command in (rollout, compare, train):
        command.add_parser(sub)
    return parser


def _user_errors() -> tuple[type[BaseException], ...]:
    from controllers.anfis import ANFISFormatError
    from controllers.types import ControllerError

    return (MecanumSimError, ControllerError, ANFISFormatError)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command in ``argv`` (default: ``sys.argv[1:]``); returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except BrokenPipeError:
        # The reader went away (e.g. `| head`): stop quietly like any Unix tool.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print(f"{parser.prog} {args.command}: interrupted; no partial output was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    except _user_errors() as exc:
        # Project errors and the controllers' ControllerError / ANFISFormatError are
        # problems with what the user gave: one line, exit 2. Anything else is a bug
        # and keeps its traceback.
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"{parser.prog} {args.command}: error: {msg}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"{parser.prog} {args.command}: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return EXIT_USAGE
