"""The process pool that runs rollouts and trainings in parallel, and stops with its parent.

Workers are fresh (spawned) interpreters with one BLAS thread each: our
matrices are small (QPs of ~10 variables, a 2000 x 192 regressor), and with two
OpenBLAS threads per process on a 2-core machine the workers fight over the
cores (measured: a 64-rule ANFIS fit took 26 s instead of 1.4 s).

Workers ignore SIGINT (a Ctrl-C in a terminal reaches the whole process
group); the parent decides. However the block using the pool ends (results,
an error, Ctrl-C, or SIGTERM turned into an exception by the CLI), the pool is
terminated and every worker joined before the block is left, so no worker
outlives its parent's block.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.pool
import os
import signal
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["worker_pool"]


@contextmanager
def worker_pool(workers: int) -> Iterator[multiprocessing.pool.Pool]:
    """A spawned process pool of ``workers`` processes, terminated and joined when the block ends.

    Args:
        workers: Number of worker processes, >= 1.
    """
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    pool = multiprocessing.get_context("spawn").Pool(workers, initializer=_ignore_sigint)
    try:
        yield pool
    finally:
        pool.terminate()
        pool.join()


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
