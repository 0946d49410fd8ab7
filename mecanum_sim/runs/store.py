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

Every line read is checked: its fields' types, the metrics a command reads
(:meth:`ResultStore.check_task`), and, when a record stands in for a job, that
its spec is that job's (:meth:`ResultStore.get`); a bad line is one
:class:`StoreError` naming the file and the line. A write error names the file.

Non-finite floats are written as ``NaN`` / ``Infinity`` (Python's JSON
extension, which Python and pandas read back); everything else is standard JSON.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mecanum_sim.errors import ConfigError
from mecanum_sim.runs.identity import canonical_numbers, job, plain, spec_hash, task_name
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


def _record(line: bytes, number: int, path: Path) -> StoreRecord:
    """One line as a record, its fields checked; :class:`StoreError` naming the file and the line otherwise."""
    try:
        obj = json.loads(line)
        record = StoreRecord(**{k: obj[k] for k in _FIELDS})
    except (ValueError, KeyError, TypeError) as exc:
        why = f"line {number} is not a record ({type(exc).__name__}: {exc})"
    else:
        bad = _bad_fields(record)
        if not bad:
            return record
        why = f"line {number}: its {', '.join(bad)} {'has' if len(bad) == 1 else 'have'} the wrong type"
    raise StoreError(
        f"result store {str(path)!r}: {why}; every line must be a JSON object with the fields "
        f"{', '.join(_FIELDS)} (remove the line or start a new store)"
    )


def _bad_fields(r: StoreRecord) -> list[str]:
    """The fields of a record whose values have the wrong type."""
    number = (int, float)
    checks = (
        ("task", isinstance(r.task, str)),
        ("spec_hash", isinstance(r.spec_hash, str) and len(r.spec_hash) == 64),
        ("seed", r.seed is None or (isinstance(r.seed, int) and not isinstance(r.seed, bool))),
        ("versions", isinstance(r.versions, dict)),
        ("wall_time_s", isinstance(r.wall_time_s, number) and not isinstance(r.wall_time_s, bool)),
        ("cpu_time_s", isinstance(r.cpu_time_s, number) and not isinstance(r.cpu_time_s, bool)),
        ("finished_at", isinstance(r.finished_at, str)),
    )
    return [name for name, ok in checks if not ok]


def _parse(data: bytes, path: Path) -> tuple[list[tuple[int, StoreRecord]], int]:
    """(line number, record) of a store file's bytes, and the length of its complete part [bytes]."""
    end = data.rfind(b"\n") + 1
    if end < len(data):
        warnings.warn(
            f"result store {str(path)!r}: the last line is incomplete ({len(data) - end} bytes, a run was killed "
            "while writing it); ignored, its job counts as not run",
            StoreWarning,
            stacklevel=3,
        )
    lines = enumerate(data[:end].splitlines(), start=1)
    return [(n, _record(line, n, path)) for n, line in lines if line.strip()], end


def _covers(stored: Any, identity: Any) -> bool:
    """Whether a stored spec holds every identity value of a job (fields a spec's identity omits may differ)."""
    if isinstance(identity, dict):
        return isinstance(stored, dict) and all(k in stored and _covers(stored[k], v) for k, v in identity.items())
    if isinstance(identity, list):
        return isinstance(stored, list) and len(stored) == len(identity) and all(map(_covers, stored, identity))
    return canonical_numbers(stored) == identity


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
    return [record for _, record in _parse(data, path)[0]]


def _bad_metrics(metrics: Any, keys: Mapping[str, type | tuple[type, ...]]) -> str | None:
    """What is wrong with a record's metrics for a reader of ``keys``, or None."""
    if not isinstance(metrics, dict):
        return f"its metrics are a {type(metrics).__name__}, not a JSON object with {', '.join(keys)}"
    missing = [k for k in keys if k not in metrics]
    if missing:
        return f"its metrics lack {', '.join(missing)}"
    wrong = [k for k, t in keys.items() if not isinstance(metrics[k], t) or isinstance(metrics[k], bool)]
    return f"its metrics {', '.join(wrong)} have the wrong type" if wrong else None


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
        if self.path.exists() and not self.path.is_file():
            kind = "a folder" if self.path.is_dir() else "not a regular file"
            raise StoreError(f"result store {str(self.path)!r} is {kind}; give a .jsonl file (new or to resume)")
        existing = self.path.is_file() and self.path.stat().st_size > 0
        try:
            self._fh = open(self.path, "r+b" if existing else "a+b")  # noqa: SIM115 (held open for the store's life)
        except OSError as exc:
            raise StoreError(f"cannot open result store {str(self.path)!r}: {exc.strerror or exc}") from None
        try:
            self._lock()
            numbered, end = _parse(self._fh.read(), self.path) if existing else ([], 0)
            records = [record for _, record in numbered]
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
        self._lines = {r.key: n for n, r in numbered}
        self._next_line = numbered[-1][0] + 1 if numbered else 1
        _warn_other_versions(records, self.path)

    def _lock(self) -> None:
        if fcntl is None:
            return
        try:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise StoreError(
                f"result store {str(self.path)!r} is being written by another process; "
                "wait for it or choose another file"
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

    def check_task(self, task: str, keys: Mapping[str, type | tuple[type, ...]] | None = None) -> None:
        """Refuse a store of another command's records, or records of ``task`` whose metrics lack ``keys``.

        Args:
            task: :func:`task_name` of the command's job function.
            keys: Metric name -> the type(s) its value must have, for what the command reads.

        Raises:
            StoreError: The store holds records, none of them of ``task``; or a record of
                ``task`` has metrics that are not an object with ``keys`` (naming file and line).
        """
        held = self.tasks
        if held and task not in held:
            raise StoreError(
                f"result store {str(self.path)!r} holds the records of another command ({', '.join(sorted(held))}), "
                f"not of this one ({task}); choose another file"
            )
        for key, record in self._records.items():
            if key[0] == task and keys is not None:
                why = _bad_metrics(record.metrics, keys)
                if why is not None:
                    raise StoreError(
                        f"result store {str(self.path)!r} line {self._lines.get(key, '?')}: {why}; "
                        "remove the line or start a new store"
                    )

    def get(self, task: str, hash_: str, job: Any = None) -> StoreRecord | None:
        """The record of job ``hash_`` of ``task``, or None if it has not finished.

        Raises:
            StoreError: ``job`` is given and the record's spec is not that job's
                (edited after the record was written), naming file and line.
        """
        record = self._records.get((task, hash_))
        if record is not None and job is not None:
            identity = canonical_numbers(plain(job, identity=True))
            if not _covers(record.spec, identity):
                raise StoreError(
                    f"result store {str(self.path)!r} line {self._lines.get(record.key, '?')}: its spec does not "
                    f"match its spec_hash {hash_[:12]}... (edited after it was written); remove the line or start "
                    "a new store"
                )
        return record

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
        try:
            self._fh.write(line.encode("utf-8"))  # one write per record: a kill leaves at most a torn tail
            self._fh.flush()
            os.fsync(self._fh.fileno())
        except OSError as exc:
            raise StoreError(f"cannot write to result store {str(self.path)!r}: {exc.strerror or exc}") from None
        written = json.loads(line)  # what load() will see: tuples as lists, numbers as JSON gives them back
        record = StoreRecord(**{k: written[k] for k in _FIELDS})
        self._lines[record.key], self._next_line = self._next_line, self._next_line + 1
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
