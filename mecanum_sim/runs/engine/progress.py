"""Progress bars for long commands: count, rate and ETA on a terminal, nothing otherwise.

One place decides whether a bar is shown, so every many-rollout command
behaves the same: a tqdm bar on stderr when stderr is a terminal, silent with
``quiet=True`` or when stderr is redirected (a log file, a pipe, CI), where
carriage-return redraws would only be noise.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, TextIO

if TYPE_CHECKING:
    from tqdm import tqdm

__all__ = ["progress_bar", "progress_enabled"]


def progress_enabled(quiet: bool = False, stream: TextIO | None = None) -> bool:
    """True when a bar should be drawn: not ``quiet`` and ``stream`` (default stderr) is a terminal."""
    stream = sys.stderr if stream is None else stream
    if quiet:
        return False
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty())


def progress_bar(
    total: int, *, desc: str = "rollouts", quiet: bool = False, resumed: int = 0, stream: TextIO | None = None
) -> tqdm:
    """A tqdm bar over ``total`` jobs (disabled per :func:`progress_enabled`).

    Args:
        total: Jobs that will run [-].
        desc: Label in front of the bar.
        quiet: Never draw.
        resumed: Jobs taken from a result store instead (shown in the label,
            not counted, so the rate and ETA are those of the jobs that run).
        stream: Where to draw (default stderr).
    """
    from tqdm import tqdm  # here: the parser of every command imports this module, only sweeps draw bars

    stream = sys.stderr if stream is None else stream
    label = f"{desc} ({resumed} from store)" if resumed else desc
    return tqdm(
        total=total,
        desc=label,
        unit="job",
        file=stream,
        disable=not progress_enabled(quiet, stream),
        dynamic_ncols=True,
        smoothing=0.1,
    )
