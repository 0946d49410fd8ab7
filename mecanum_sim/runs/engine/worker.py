"""What runs inside an engine's worker process: one job, timed, with the versions it ran under.

Every engine (serial, local pool, Ray) executes a job through :func:`execute`,
so the timing, the version report and the per-process state (the model cache
of :mod:`mecanum_sim.physics.model_cache`) behave the same on every engine. The
module also holds the process set-up the local pool needs: one BLAS thread per
worker, SIGINT ignored (Ctrl-C reaches only the parent, which cancels), and an
exit when the parent dies, so no worker is orphaned.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any, NamedTuple

__all__ = [
    "Outcome",
    "BLAS_ENV",
    "execute",
    "exit_with_parent",
    "init_worker",
    "mujoco_log_settings",
    "one_blas_thread",
    "warm_up",
]

_PR_SET_PDEATHSIG = 1  # linux/prctl.h

#: Environment that pins every BLAS / OpenMP library to one thread: the matrices
#: are tiny (QPs of ~10 variables), more threads per process only fight over the
#: cores, and the thread count changes floating-point sums.
BLAS_ENV: dict[str, str] = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


class Outcome(NamedTuple):
    """One finished job, as a worker reports it.

    Attributes:
        result: What the job function returned.
        wall_time_s: Wall time of the job function in the worker [s].
        cpu_time_s: CPU time the worker process spent on it [s] (unlike the
            wall time, independent of other load on the machine).
        versions: Package and platform versions of the worker
            (:func:`mecanum_sim.runs.store.versions`), or None when not asked for.
    """

    result: Any
    wall_time_s: float
    cpu_time_s: float
    versions: dict[str, str] | None


def execute(fn: Callable[[Any], Any], job: Any, want_versions: bool) -> Outcome:
    """Run ``fn(job)`` and time it; the versions are those of the process that ran it.

    The versions come from the worker, not the parent, because on a Ray
    cluster the job may run on another machine with other packages.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    result = fn(job)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    if want_versions:
        from mecanum_sim.runs.versions import versions

        return Outcome(result, wall, cpu, versions())
    return Outcome(result, wall, cpu, None)


def mujoco_log_settings() -> tuple[bool, bool, str]:
    """This process's MuJoCo message settings (to console, to file, file name), for :func:`init_worker`."""
    import mujoco

    log = mujoco.MjLogConfig.get()
    return bool(log.logto_console), bool(log.logto_file), str(log.logfile)


def init_worker(log_settings: tuple[bool, bool, str] | None = None, parent_pid: int | None = None) -> None:
    """Pool-worker initializer: ignore SIGINT (the parent cancels), log like the parent, and die with the parent.

    Args:
        log_settings: The parent's :func:`mujoco_log_settings`, so that a
            worker logs MuJoCo warnings where the parent does (the CLI: to
            stderr, never to a ``MUJOCO_LOG.TXT`` in the current folder).
        parent_pid: The parent's pid: the worker exits when the parent is gone
            (:func:`exit_with_parent`), even if the parent was SIGKILLed.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent_pid is not None:
        exit_with_parent(parent_pid)
    if log_settings is not None:
        import mujoco

        log = mujoco.MjLogConfig.get()
        log.logto_console, log.logto_file, log.logfile = log_settings
        log.set()


def exit_with_parent(parent_pid: int, poll_s: float = 0.5) -> None:
    """End this process when its parent ``parent_pid`` dies, however it dies (SIGKILL, the OOM killer).

    On Linux the kernel sends SIGKILL on the parent's death (``prctl(PR_SET_PDEATHSIG)``);
    everywhere a daemon thread also polls ``os.getppid()`` and exits the process
    once the parent is no longer it (the parent's death re-parents the process).
    """
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:  # the parent died before the line above: nobody would signal
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(1)  # an orphan has nothing to finish: its results have no reader

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def warm_up() -> int:
    """A no-op job that makes a pool start its workers; returns the worker's pid."""
    return os.getpid()


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """Set :data:`BLAS_ENV` while worker processes are spawned, then restore the parent's environment.

    A spawned child copies the environment when it starts; BLAS reads it when
    numpy is first imported, which in a worker happens before any initializer
    could run, so the variables must be in place at spawn time.
    """
    saved = {k: os.environ.get(k) for k in BLAS_ENV}
    os.environ.update(BLAS_ENV)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
