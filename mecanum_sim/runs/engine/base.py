"""The engine interface: run one function over many jobs, results in job order.

Every many-rollout command (compare, sweeps, ANFIS labelling, evaluate) goes
through :meth:`Engine.map`, so one ``--engine`` flag moves all of them from
one process to a local pool or a Ray cluster. What is common to every engine
lives here: skipping jobs a :class:`~mecanum_sim.runs.store.ResultStore` already
holds (and running identical specs once), appending each finished job to the
store as it finishes, the progress bar, SIGTERM handled like Ctrl-C, and
naming the failed job in an exception. An engine subclass only says how a list
of jobs is executed and how to cancel it.
"""

from __future__ import annotations

import abc
import contextlib
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from typing import TYPE_CHECKING, Any, Generic, NamedTuple, TypeVar

from mecanum_sim.errors import ConfigError, MecanumSimError
from mecanum_sim.runs.engine.progress import progress_bar
from mecanum_sim.runs.engine.worker import Outcome

if TYPE_CHECKING:
    from mecanum_sim.runs.store import ResultStore

__all__ = [
    "WORKER_MEMORY_B",
    "Completed",
    "Engine",
    "WorkerDied",
    "check_workers",
    "default_workers",
    "mark_job",
    "worker_limit",
]

J = TypeVar("J")
R = TypeVar("R")


class Completed(NamedTuple, Generic[R]):
    """One job's result as :meth:`Engine.imap_unordered` yields it.

    Attributes:
        index: Position of the job in the ``jobs`` given [-].
        result: The job function's return value (with a store: as the store holds it).
        wall_time_s: Wall time of the job where it ran [s].
        cpu_time_s: CPU time of the job where it ran [s].
        from_store: True when taken from the store instead of run.
    """

    index: int
    result: R
    wall_time_s: float
    cpu_time_s: float
    from_store: bool


def default_workers() -> int:
    """One worker per core this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


#: Memory one local worker process needs, roughly (interpreter, MuJoCo, numpy, a model) [B].
WORKER_MEMORY_B = 150 * 2**20


def _available_memory_b() -> int | None:
    """``MemAvailable`` of /proc/meminfo [B], or None where there is none."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def worker_limit() -> tuple[int, str]:
    """The most workers worth starting here, and why: one per core, fewer if the available memory holds fewer."""
    cores = default_workers()
    available = _available_memory_b()
    if available is not None and available // WORKER_MEMORY_B < cores:
        most = max(1, available // WORKER_MEMORY_B)
        return most, f"{available / 2**30:.2g} GiB of memory available, about 150 MB per worker"
    return cores, f"{cores} cores here; more workers than cores only share them"


def check_workers(workers: int | None) -> int:
    """``workers`` validated (None: :func:`default_workers`)."""
    if workers is None:
        return default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(
            f"workers must be an integer >= 1 (or None: one per core, {default_workers()} here), got {workers!r}"
        )
    return workers


class Engine(abc.ABC):
    """Runs ``fn(job)`` for many jobs; use as a context manager so workers are released.

    Subclasses implement :meth:`_start` and :meth:`_run`. An engine is reusable
    across :meth:`map` calls (workers and their model caches persist) until
    :meth:`close`.

    Args:
        workers: Parallel jobs (None: one per core) [-].
    """

    #: Registry name (the CLI's ``--engine`` value).
    name: str = ""

    def __init__(self, workers: int | None = None):
        self.workers = check_workers(workers)
        self.start_cost_s: float | None = None

    # -------------------------------------------------------------- lifecycle
    def start(self) -> float:
        """Start the workers now (otherwise the first :meth:`map` does); returns the fixed start cost [s].

        The cost (spawning processes, starting or joining a Ray cluster, one
        warm-up task per worker) is paid once per engine, so benchmarks report
        it apart from the per-job rate.
        """
        if self.start_cost_s is None:
            t0 = time.perf_counter()
            self._start()
            self.start_cost_s = time.perf_counter() - t0
        return self.start_cost_s

    def close(self) -> None:
        """Release the workers (a closed engine starts again on the next :meth:`map`)."""
        self.start_cost_s = None

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @abc.abstractmethod
    def _start(self) -> None:
        """Bring up the workers."""

    @abc.abstractmethod
    def _run(self, fn: Callable[[J], R], jobs: list[J], want_versions: bool) -> Iterator[tuple[int, Outcome]]:
        """Execute ``jobs``; yield ``(position, outcome)`` as each finishes.

        If the generator is closed or raises before the end, the jobs still
        running must be cancelled and no worker may outlive the engine's use.
        """

    # ------------------------------------------------------------------- API
    def map(
        self,
        fn: Callable[[J], R],
        jobs: Iterable[J],
        *,
        progress: bool = True,
        desc: str = "rollouts",
        store: ResultStore | None = None,
    ) -> list[R]:
        """``[fn(job) for job in jobs]``, run on this engine; results in job order.

        Args:
            fn: A module-level (picklable) function of one job. With a store it
                must return JSON values (e.g. a dict of metrics).
            jobs: Picklable plain-value job descriptions (e.g. ``RolloutSpec``).
            progress: Draw a progress bar (count, rate, ETA) when stderr is a
                terminal; False for ``--quiet``.
            desc: Label of the progress bar.
            store: A :class:`mecanum_sim.runs.store.ResultStore`: jobs it holds are
                not run, each finished job is appended as it finishes.

        Raises:
            Exception: The first job's exception, with a note naming the job;
                jobs still running are cancelled, finished ones stay in the store.
            KeyboardInterrupt, SystemExit: Ctrl-C or SIGTERM; workers are stopped first.
        """
        jobs = list(jobs)
        results: list[Any] = [None] * len(jobs)
        for done in self.imap_unordered(fn, jobs, progress=progress, desc=desc, store=store):
            results[done.index] = done.result
        return results

    def imap_unordered(
        self,
        fn: Callable[[J], R],
        jobs: Iterable[J],
        *,
        progress: bool = True,
        desc: str = "rollouts",
        store: ResultStore | None = None,
    ) -> Iterator[Completed[R]]:
        """Like :meth:`map`, but yield each :class:`Completed` as it finishes (stored ones first).

        Closing the iterator early cancels the jobs still running.
        """
        jobs = list(jobs)
        task, stored, to_run, same = _plan(fn, jobs, store)
        for i, record in stored:
            yield Completed(i, record.metrics, record.wall_time_s, record.cpu_time_s, True)
        if not to_run:
            return  # nothing to do: do not start workers for it
        bar = progress_bar(len(to_run), desc=desc, quiet=not progress, resumed=len(stored))
        with bar, _sigterm_raises():
            runner = self._run(fn, [jobs[i] for i in to_run], store is not None)
            try:
                for position, outcome in runner:
                    i = to_run[position]
                    result = outcome.result
                    if store is not None:
                        result = store.append(task, jobs[i], outcome).metrics
                    bar.update(1)
                    for j in same[i]:
                        yield Completed(j, result, outcome.wall_time_s, outcome.cpu_time_s, False)
            except WorkerDied as exc:
                i = to_run[exc.job_position] if exc.job_position is not None else None
                raise WorkerDied(_died_message(exc, i, jobs, store), exc.job_position) from exc
            except Exception as exc:
                position = getattr(exc, "job_position", None)
                if position is not None:
                    exc.add_note(f"(in job {to_run[position]}: {jobs[to_run[position]]!r})")
                raise
            finally:
                runner.close()


def _plan(fn: Callable, jobs: list, store: ResultStore | None) -> tuple[str, list, list[int], dict[int, list[int]]]:
    """What to take from the store and what to run: with a store, identical specs run once and share the result.

    Returns:
        The task name, the stored ``(index, record)`` pairs, the indices to run,
        and for each index to run the indices that receive its result.
    """
    if store is None:
        return "", [], list(range(len(jobs))), {i: [i] for i in range(len(jobs))}
    from mecanum_sim.runs.store import spec_hash, task_name

    task = task_name(fn)
    stored, to_run, same, first = [], [], {}, {}
    for i, key in enumerate(spec_hash(job) for job in jobs):
        record = store.get(task, key, jobs[i])
        if record is not None:
            stored.append((i, record))
        elif key in first:
            same[first[key]].append(i)
        else:
            first[key] = i
            to_run.append(i)
            same[i] = [i]
    return task, stored, to_run, same


class WorkerDied(MecanumSimError):
    """A worker process died while it ran a job (killed by a signal, out of memory, a crash in native code)."""

    def __init__(self, message: str, job_position: int | None = None) -> None:
        super().__init__(message)
        self.job_position = job_position


def _died_message(exc: WorkerDied, index: int | None, jobs: list, store: ResultStore | None) -> str:
    """One line: what died, in which job, and how to continue without losing the finished runs."""
    job = f" in job {index} of {len(jobs)} ({jobs[index]!r})" if index is not None else ""
    if store is not None:
        resume = f"the finished runs are kept in {str(store.path)!r}: run again with --store {store.path} --resume"
    else:
        resume = "run again with --store FILE to keep finished runs, and --resume to continue from them"
    return f"{exc}{job}; {resume}"


def mark_job(exc: BaseException, position: int) -> BaseException:
    """Tag an exception raised by job ``position`` of :meth:`Engine._run` (the base class names the job)."""
    exc.job_position = position
    return exc


@contextlib.contextmanager
def _sigterm_raises() -> Iterator[None]:
    """Treat SIGTERM like Ctrl-C while jobs run, so the engine stops its workers before the process ends.

    Only the main thread can install signal handlers; elsewhere this does nothing.
    """
    if threading.current_thread() is not threading.main_thread() or callable(signal.getsignal(signal.SIGTERM)):
        yield  # not allowed here, or the caller (the CLI) already turns SIGTERM into an exception
        return

    def handler(signum, frame):
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
