"""The process pool that runs rollouts and trainings in parallel, and stops with its parent.

Workers are fresh (spawned) interpreters with one BLAS thread each: our
matrices are small (QPs of ~10 variables, a 2000 x 192 regressor), and with two
OpenBLAS threads per process on a 2-core machine the workers fight over the
cores (measured: a 64-rule ANFIS fit took 26 s instead of 1.4 s).

Workers ignore SIGINT (a Ctrl-C in a terminal reaches the whole process
group); the parent decides. However the block using the pool ends (results,
an error, Ctrl-C, or SIGTERM turned into an exception by the CLI), the pool is
terminated (SIGTERM to each worker) and every worker joined before the block
is left, so no worker outlives its parent's block.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.pool
import os
import signal
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["worker_pool"]

_DEFERRED = {signal.SIGINT, signal.SIGTERM}


@contextmanager
def worker_pool(workers: int) -> Iterator[multiprocessing.pool.Pool]:
    """A spawned process pool of ``workers`` processes, terminated and joined when the block ends.

    Workers log MuJoCo messages as this process does (to the console, to a
    file, both) and ignore SIGINT.

    Args:
        workers: Number of worker processes, >= 1.
    """
    import mujoco

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    log = mujoco.MjLogConfig.get()
    pool = None
    try:
        # SIGINT / SIGTERM wait until the pool exists, so that the clean-up below sees every worker.
        with _signals_deferred():
            pool = multiprocessing.get_context("spawn").Pool(workers, initializer=_init_worker, initargs=(log.logto_console, log.logto_file, log.logfile))
        yield pool
    finally:
        if pool is not None:
            pool.terminate()
            pool.join()


@contextmanager
def _signals_deferred() -> Iterator[None]:
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, _DEFERRED)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _init_worker(logto_console: bool, logto_file: bool, logfile: str) -> None:
    """Worker start-up: ignore SIGINT (the parent decides), take SIGTERM again, log MuJoCo like the parent."""
    import mujoco

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # A spawned child inherits the signal mask of the moment it was started (inside _signals_deferred).
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _DEFERRED)
    log = mujoco.MjLogConfig.get()
    log.logto_console, log.logto_file, log.logfile = logto_console, logto_file, logfile
    log.set()
