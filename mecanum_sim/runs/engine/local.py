"""The local engine: a pool of spawned worker processes on this machine, one per core by default.

Workers are fresh interpreters (the ``spawn`` start method: no copied MuJoCo
or thread state), each with one BLAS thread, SIGINT ignored and MuJoCo messages
logged where the parent logs them; they live as long as the engine, so the
per-process model cache (:mod:`mecanum_sim.physics.model_cache`) serves every job
after a worker's first. On Ctrl-C, SIGTERM, a failed job or an abandoned
iterator the parent cancels the queue and terminates the workers; if the parent
itself is killed, the workers exit on their own
(:func:`~mecanum_sim.runs.engine.worker.exit_with_parent`). A worker that dies
raises :class:`~mecanum_sim.runs.engine.base.WorkerDied`, naming the job.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from mecanum_sim.runs.engine.base import Engine, WorkerDied, mark_job
from mecanum_sim.runs.engine.worker import Outcome, execute, init_worker, mujoco_log_settings, one_blas_thread, warm_up

__all__ = ["LocalEngine"]


class LocalEngine(Engine):
    """A process pool on this machine.

    Args:
        workers: Worker processes (None: one per core) [-].
    """

    name = "local"

    def __init__(self, workers: int | None = None):
        super().__init__(workers)
        self._pool: ProcessPoolExecutor | None = None

    def _start(self) -> None:
        with one_blas_thread():
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=init_worker,
                initargs=(mujoco_log_settings(), os.getpid()),
            )
            # A spawn pool starts a worker per submit while none is idle: as many
            # warm-ups as workers start them all, inside the one-BLAS-thread environment.
            warm = [self._pool.submit(warm_up) for _ in range(self.workers)]
        try:
            for future in warm:
                future.result()
        except BrokenProcessPool as exc:
            killed = _killed_by(self._pool)
            self._terminate()
            if killed:
                raise WorkerDied(f"a worker process was killed by {killed} while starting") from exc
            raise RuntimeError(
                "the worker processes could not start; a script that runs an engine must start it under "
                "`if __name__ == '__main__':` (workers are spawned and import the main module)"
            ) from exc

    @property
    def worker_pids(self) -> list[int]:
        """Process ids of the running workers (empty before start and after close)."""
        return [] if self._pool is None else sorted(p.pid for p in (self._pool._processes or {}).values())

    def _run(self, fn: Callable, jobs: list, want_versions: bool) -> Iterator[tuple[int, Outcome]]:
        self.start()
        futures: dict[Future, int] = {
            self._pool.submit(execute, fn, job, want_versions): k for k, job in enumerate(jobs)
        }
        finished = False
        try:
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in sorted(done, key=futures.get):
                    try:
                        outcome = future.result()
                    except BrokenProcessPool as exc:
                        how = _killed_by(self._pool) or "a crash or an exit in native code"
                        raise WorkerDied(f"a worker process died ({how})", futures[future]) from exc
                    except Exception as exc:
                        raise mark_job(exc, futures[future]) from None
                    yield futures[future], outcome
            finished = True
        finally:
            if not finished:
                self._terminate()

    def _terminate(self) -> None:
        """Cancel what is queued and stop the workers now (their running jobs are lost, by design)."""
        pool, self._pool = self._pool, None
        self.start_cost_s = None
        if pool is None:
            return
        # Python < 3.14 has no public way to stop a pool's running workers.
        processes = list((pool._processes or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(timeout=5.0)
            if process.is_alive():
                process.kill()
                process.join()

    def close(self) -> None:
        """Shut the pool down (waits for nothing: no job is running between maps)."""
        pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
        super().close()


def _killed_by(pool: ProcessPoolExecutor | None, wait_s: float = 2.0) -> str | None:
    """The signal that ended a worker of ``pool`` (SIGKILL first: the pool itself stops the others with SIGTERM).

    A worker's death is seen (its pipe closes) a moment before its exit status
    can be read, so this waits up to ``wait_s`` for the statuses.
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())
    deadline = time.monotonic() + wait_s
    while True:
        codes = [p.exitcode for p in processes]
        signals = [signal.Signals(-c).name for c in codes if c is not None and c < 0]
        if "SIGKILL" in signals:
            return "SIGKILL: killed, e.g. by the out-of-memory killer"
        if None not in codes or time.monotonic() > deadline:
            return next((name for name in signals if name != "SIGTERM"), "SIGTERM" if signals else None)
        time.sleep(0.02)
