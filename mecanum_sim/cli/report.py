"""What the commands print and write: number formatting, the metrics table, output to a file or stdout."""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager

from mecanum_sim.io.files import json_text, write_text_atomic

__all__ = ["finite_or_none", "fmt", "metrics_table", "say_error", "stdout_to_stderr", "write_json", "write_text"]


def fmt(value) -> str:
    """A table cell: ``-`` for None, 6 significant digits for floats."""
    if value is None:
        return "-"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return f"{value:.6g}"
    return str(value)


def metrics_table(metrics: dict, labels: dict | None = None) -> str:
    """The metrics as aligned lines: label, key, value, unit (``labels``: key -> (label, unit), default the paper's)."""
    from mecanum_sim.task.metrics import METRIC_LABELS

    labels = METRIC_LABELS if labels is None else labels
    rows = [(labels.get(k, (k, ""))[0], k, fmt(v), labels.get(k, ("", ""))[1]) for k, v in metrics.items()]
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    w2 = max(len(r[2]) for r in rows)
    return "\n".join(f"  {a:<{w0}}  {b:<{w1}}  {c:>{w2}} {d}" for a, b, c, d in rows)


def finite_or_none(d: dict) -> dict:
    """``d`` with non-finite floats replaced by None (JSON has no NaN)."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def say_error(command: str, message: str) -> None:
    """One line on stderr, prefixed with the command like every error of the CLI."""
    print(f"mecanum-sim {command}: {message}", file=sys.stderr)


def write_text(file: str, text: str, what: str) -> None:
    """Write ``text`` to ``file`` atomically, or to stdout for ``-``."""
    if file == "-":
        sys.stdout.write(text)
        return
    write_text_atomic(file, text, what)


def write_json(file: str, doc, what: str = "JSON") -> None:
    """Write ``doc`` as indented JSON to ``file`` atomically, or to stdout for ``-``."""
    write_text(file, json_text(doc), what)


@contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Point file descriptor 1 at stderr for the block (what C libraries print included), then restore it."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
