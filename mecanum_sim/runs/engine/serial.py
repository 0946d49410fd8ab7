"""The serial engine: every job in the calling process, one after the other.

For debugging (breakpoints, profilers see the job), for a single core, and as
the reference the parallel engines must reproduce bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

from mecanum_sim.errors import ConfigError
from mecanum_sim.runs.engine.base import Engine, mark_job
from mecanum_sim.runs.engine.worker import Outcome, execute

__all__ = ["SerialEngine"]


class SerialEngine(Engine):
    """Runs jobs in this process (``workers`` is always 1)."""

    name = "serial"

    def __init__(self, workers: int | None = 1):
        super().__init__(1 if workers is None else workers)
        if self.workers != 1:
            raise ConfigError(
                f"the serial engine runs one job at a time; got workers={workers!r} (use --engine local for a pool)"
            )

    def _start(self) -> None:
        pass

    def _run(self, fn: Callable, jobs: list, want_versions: bool) -> Iterator[tuple[int, Outcome]]:
        for position, job in enumerate(jobs):
            try:
                outcome = execute(fn, job, want_versions)
            except Exception as exc:
                raise mark_job(exc, position) from None
            yield position, outcome
