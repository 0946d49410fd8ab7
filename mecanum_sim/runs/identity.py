"""The stable identity of a job: its plain (JSON) values, their hash, and the name its records carry.

A result store matches a job to a record by ``(task_name(fn), spec_hash(job))``;
both are the same in any process, on any machine and Python version.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["canonical_numbers", "job", "plain", "spec_hash", "task_name"]


def plain(value: Any, *, identity: bool = False) -> Any:
    """``value`` as JSON values: dataclasses and NamedTuples as dicts, tuples as lists, numpy values as numbers
    and lists, paths as strings.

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
        f"{type(value).__name__} value {value!r} has no plain (JSON) form; "
        "use numbers, strings, lists, dicts or dataclasses"
    )


def canonical_numbers(value: Any) -> Any:
    # 25 and 25.0 describe the same rollout: integral floats hash as integers.
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        return int(value)
    if isinstance(value, dict):
        return {k: canonical_numbers(v) for k, v in value.items()}
    if isinstance(value, list):
        return [canonical_numbers(v) for v in value]
    return value


def spec_hash(spec: Any) -> str:
    """Stable identity of a job: sha256 (hex) of the canonical JSON of its plain values.

    Canonical: keys sorted, no whitespace, floats in their shortest round-trip
    form, integral floats as integers. The same spec gives the same hash in
    any process, on any machine and Python version.
    """
    text = json.dumps(
        canonical_numbers(plain(spec, identity=True)), sort_keys=True, separators=(",", ":"), ensure_ascii=True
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
