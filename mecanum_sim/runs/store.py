"""An append-only, resumable result store: one JSON line per finished job.

Every record holds what is needed to trust and re-render a result without
re-running it: the job's spec (plain values) and its stable hash, the seed,
the versions of the worker that ran it (mecanum_sim, mujoco, numpy, osqp,
gymnasium, a digest of the project's source, python, platform), the metrics
the job returned and its wall and CPU time.
Each record is flushed and fsynced before the next one is written, so killing
a sweep loses at most the jobs that were running. A record counts once its
newline is on disk: a torn last line (killed mid-write) is reported with a
:class:`StoreWarning` and ignored, and ``resume=True`` truncates it away
before appending. Tables are computed from :func:`load`.

Non-finite floats are written as ``NaN`` / ``Infinity`` (Python's JSON
extension, which Python and pandas read back); everything else is standard JSON.
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import json
import math
import os
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mecanum_sim.errors import ConfigError
from mecanum_sim.runs.versions import versions

if TYPE_CHECKING:
    from mecanum_sim.runs.engine.worker import Outcome

try:
    import fcntl
except ImportError:  # Windows: no advisory lock, one writer is then the user's job
    fcntl = None

__all__ = [
    "StoreError",
    "StoreWarning",
    "StoreRecord",
    "ResultStore",
    "load",
    "plain",
    "job",
    "spec_hash",
    "task_name",
    "versions",
]

SCHEMA = 1
_FIELDS = ("task", "spec_hash", "spec", "seed", "versions", "metrics", "wall_time_s", "cpu_time_s", "finished_at")


class StoreError(ConfigError):
    """A result store file cannot be used: unreadable, corrupt inside, in use, or not to be overwritten."""


class StoreWarning(UserWarning):
    """A result store had an incomplete last line (ignored), or resumed records came from other versions."""


@dataclasses.dataclass(frozen=True)
class StoreRecord:
    """One finished job.

    Attributes:
        task: Job function that produced it (``module.qualname``).
        spec_hash: :func:`spec_hash` of ``spec``.
        spec: The job's plain values (:func:`plain`).
        seed: ``spec["seed"]`` when the spec has one, else None.
        versions: Versions of the process that ran it (:func:`versions`).
        metrics: What the job function returned (JSON values).
        wall_time_s: Wall time of the job [s].
        cpu_time_s: CPU time of the job in its worker [s].
        finished_at: UTC time the record was written (ISO 8601).
    """

    task: str
    spec_hash: str
    spec: Any
    seed: int | None
    versions: dict[str, str]
    metrics: Any
    wall_time_s: float
    cpu_time_s: float
    finished_at: str

    @property
    def key(self) -> tuple[str, str]:
        """``(task, spec_hash)``: what resuming matches on."""
        return (self.task, self.spec_hash)


def plain(value: Any, *, identity: bool = False) -> Any:
    """``value`` as JSON values: dataclasses and NamedTuples as dicts, tuples as lists, numpy scalars and arrays as numbers and lists, paths as strings.

    With ``identity`` (the form :func:`spec_hash` hashes), a dataclass with an
    ``identity_omits()`` method leaves out the fields it names: how a job runs
    rather than what it computes (a thread count), a field added after records
    exist while it is unset (so they keep their keys), or a file's path once
    the file's digest stands for it.

    Raises:
        TypeError: A value has no plain form (say which type).
    """
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        omits = set(value.identity_omits()) if identity and hasattr(value, "identity_omits") else set()
        return {
            f.name: plain(getattr(value, f.name), identity=identity)
            for f in dataclasses.fields(value)
            if f.name not in omits
        }
    if isinstance(value, tuple) and hasattr(value, "_asdict"):
        return {k: plain(v, identity=identity) for k, v in value._asdict().items()}
    if isinstance(value, Mapping):
        return {str(k): plain(v, identity=identity) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v, identity=identity) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if hasattr(value, "tolist") and hasattr(value, "dtype"):  # numpy scalar or array
        return plain(value.tolist())
    raise TypeError(
        f"{type(value).__name__} value {value!r} has no plain (JSON) form; use numbers, strings, lists, dicts or dataclasses"
    )


def _canonical_numbers(value: Any) -> Any:
    # 25 and 25.0 describe the same rollout: integral floats hash as integers.
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        return int(value)
    if isinstance(value, dict):
        return {k: _canonical_numbers(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_canonical_numbers(v) for v in value]
    return value


def spec_hash(spec: Any) -> str:
    """Stable identity of a job: sha256 (hex) of the canonical JSON of its plain values.

    Canonical: keys sorted, no whitespace, floats in their shortest round-trip
    form, integral floats as integers. The same spec gives the same hash in
    any process, on any machine and Python version.
    """
    text = json.dumps(
        _canonical_numbers(plain(spec, identity=True)), sort_keys=True, separators=(",", ":"), ensure_ascii=True
    )
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def task_name(fn: Callable) -> str:
    """The name a job function's records are stored under: its :func:`job` name, else ``module.qualname``.

    Records of different functions never stand in for each other.
    """
    named = getattr(fn, "job_name", None)
    if named is not None:
        return named
    return f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', type(fn).__name__)}"


def job(name: str) -> Callable[[Callable], Callable]:
    """Give a job function the stable name its store records carry, so moving its module keeps them valid."""

    def named(fn: Callable) -> Callable:
        fn.job_name = name
        return fn

    return named


def _parse(data: bytes, path: Path) -> tuple[list[StoreRecord], int]:
    """Records of a store file's bytes, and the length of its complete part [bytes]."""
    end = data.rfind(b"\n") + 1
    if end < len(data):
        warnings.warn(
            f"result store {str(path)!r}: the last line is incomplete ({len(data) - end} bytes, a run was killed while writing it); "
            "ignored, its job counts as not run",
            StoreWarning,
            stacklevel=3,
        )
    records = []
    for number, line in enumerate(data[:end].splitlines(), start=1):
        if not line.strip():
            continue
        try:
            obj = json.loads(line)
            records.append(StoreRecord(**{k: obj[k] for k in _FIELDS}))
        except (ValueError, KeyError, TypeError) as exc:
            raise StoreError(
                f"result store {str(path)!r}: line {number} is not a record ({type(exc).__name__}: {exc}); "
                f"every line must be a JSON object with the fields {', '.join(_FIELDS)}"
            ) from None
    return records, end


def load(path: str | os.PathLike) -> list[StoreRecord]:
    """Every complete record of a store file, in the order written (a torn last line is warned about and left out).

    Raises:
        StoreError: The file does not exist or a line before the last is not a record.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise StoreError(f"cannot read result store {str(path)!r}: {exc.strerror or exc}") from None
    return _parse(data, path)[0]


class ResultStore:
    """An open result store that an engine appends to (see the module docstring).

    Args:
        path: The JSON Lines file.
        resume: Continue an existing file: its records are skipped by the
            engine and yielded as results. Without it, a file that already
            holds records is refused rather than mixed with a new sweep.

    Raises:
        StoreError: The file holds records and ``resume`` is False, is
            corrupt, cannot be opened, or another process is writing it.
    """

    def __init__(self, path: str | os.PathLike, *, resume: bool = False):
        self.path = Path(path)
        existing = self.path.is_file() and self.path.stat().st_size > 0
        try:
            self._fh = open(self.path, "r+b" if existing else "a+b")  # noqa: SIM115 (held open for the store's life)
        except OSError as exc:
            raise StoreError(f"cannot open result store {str(self.path)!r}: {exc.strerror or exc}") from None
        try:
            self._lock()
            records, end = _parse(self._fh.read(), self.path) if existing else ([], 0)
            if records and not resume:
                raise StoreError(
                    f"result store {str(self.path)!r} already holds {len(records)} records; "
                    "resume it (resume=True, --resume) or choose a new file"
                )
            self._fh.truncate(end)  # drop a torn last line so the next record starts on its own line
            self._fh.seek(0, os.SEEK_END)
            if not existing:
                _fsync_folder(self.path.parent)
        except BaseException:
            self._fh.close()
            raise
        self._records = {r.key: r for r in records}
        _warn_other_versions(records, self.path)

    def _lock(self) -> None:
        if fcntl is None:
            return
        try:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise StoreError(
                f"result store {str(self.path)!r} is being written by another process; wait for it or choose another file"
            ) from None

    def __len__(self) -> int:
        return len(self._records)

    @property
    def records(self) -> list[StoreRecord]:
        """The records held (resumed ones first), one per key."""
        return list(self._records.values())

    @property
    def tasks(self) -> set[str]:
        """The job functions (:func:`task_name`) whose records the store holds."""
        return {task for task, _ in self._records}

    def check_task(self, task: str) -> None:
        """Refuse to add records of ``task`` to a store that holds only other tasks' records (another command's store).

        A store may hold several tasks' records (they never stand in for each
        other); the CLI's commands call this so that ``--store`` of another
        command is an error, not a silent mix.

        Raises:
            StoreError: The store holds records, none of them of ``task``.
        """
        held = self.tasks
        if held and task not in held:
            raise StoreError(
                f"result store {str(self.path)!r} holds the records of another command ({', '.join(sorted(held))}), "
                f"not of this one ({task}); choose another file"
            )

    def get(self, task: str, hash_: str) -> StoreRecord | None:
        """The record of job ``hash_`` of ``task``, or None if it has not finished."""
        return self._records.get((task, hash_))

    def append(self, task: str, spec: Any, outcome: Outcome) -> StoreRecord:
        """Write one finished job (flushed and fsynced) and return its record as :func:`load` will read it.

        Args:
            task: :func:`task_name` of the job function.
            spec: The job.
            outcome: What the worker reported: the job function's result
                (JSON values, e.g. a dict of metrics), times and versions.

        Raises:
            TypeError: The result is not JSON (say what is).
        """
        spec_plain = plain(spec)
        obj = {
            "schema": SCHEMA,
            "task": task,
            "spec_hash": spec_hash(spec),
            "spec": spec_plain,
            "seed": spec_plain.get("seed") if isinstance(spec_plain, dict) else None,
            "versions": outcome.versions or {},
            "metrics": plain(outcome.result),
            "wall_time_s": float(outcome.wall_time_s),
            "cpu_time_s": float(outcome.cpu_time_s),
            "finished_at": datetime.datetime.now(datetime.UTC).isoformat(timespec="milliseconds"),
        }
        line = json.dumps(obj, separators=(",", ":")) + "\n"
        self._fh.write(line.encode("utf-8"))  # one write per record: a kill leaves at most a torn tail
        self._fh.flush()
        os.fsync(self._fh.fileno())
        written = json.loads(line)  # what load() will see: tuples as lists, numbers as JSON gives them back
        record = StoreRecord(**{k: written[k] for k in _FIELDS})
        self._records[record.key] = record
        return record

    def close(self) -> None:
        """Release the file (and its lock)."""
        self._fh.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


#: Entries of :func:`versions` that must agree for resumed records to mix with new ones
#: (the platform may differ between the machines of a cluster).
_MUST_MATCH = ("mecanum_sim", "mujoco", "numpy", "osqp", "gymnasium", "source", "python")


def _warn_other_versions(records: list[StoreRecord], path: Path) -> None:
    """Warn when resumed records were made with other packages or other code than this process has."""
    here = versions()
    differ = sorted({k for r in records for k in _MUST_MATCH if r.versions.get(k) != here[k]})
    if differ:
        n = sum(any(r.versions.get(k) != here[k] for k in _MUST_MATCH) for r in records)
        warnings.warn(
            f"result store {str(path)!r}: {n} of {len(records)} records were made with other {', '.join(differ)} "
            f"than this process has; they are reused as they are (start a new store to re-run them)",
            StoreWarning,
            stacklevel=3,
        )


def _fsync_folder(folder: Path) -> None:
    # A new file's directory entry is durable only once the folder is synced.
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
