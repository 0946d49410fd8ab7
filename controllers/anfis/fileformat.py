"""The ANFIS parameter file: a readable JSON document, its writer and its checked reader.

Format ``mecanum-sim-anfis``, version 1: ``mf_type``, one entry per input
(``name``, ``centers``, ``widths`` and, for bell MFs, ``slopes``), the
``output`` name, the rule ``consequents`` (one row ``[p_1 .. p_d, s]`` per
rule, grid in C order) and free ``metadata``. Every way a file can be wrong
is an :class:`ANFISFormatError` naming the file.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from controllers.types import ControllerError

__all__ = ["ANFISFormatError", "FORMAT_NAME", "FORMAT_VERSION", "to_dict", "save", "from_dict", "load"]

FORMAT_NAME = "mecanum-sim-anfis"
FORMAT_VERSION = 1


class ANFISFormatError(ControllerError):
    """An ANFIS parameter file is unreadable, of another format or version, or inconsistent."""


def to_dict(model: Any, metadata: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The JSON document of ``model`` (``metadata`` merged over ``model.metadata``)."""
    slopes = model.slopes
    inputs = []
    for i, (name, c, w) in enumerate(zip(model.input_names, model.centers, model.widths)):
        entry: dict[str, Any] = {"name": name, "centers": c.tolist(), "widths": w.tolist()}
        if slopes is not None:
            entry["slopes"] = slopes[i].tolist()
        inputs.append(entry)
    return {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "model": "first-order Sugeno ANFIS, grid partition, product t-norm",
        "mf_type": model.mf_type,
        "inputs": inputs,
        "output": {"name": model.output_name},
        "rule_order": "grid in C order: the last input's MF index varies fastest",
        "consequents": model.consequents.tolist(),
        "metadata": {**model.metadata, **(metadata or {})},
    }


def save(model: Any, path: str | Path, metadata: Mapping[str, Any] | None = None) -> None:
    """Write :func:`to_dict` of ``model`` to ``path`` as indented JSON."""
    text = json.dumps(to_dict(model, metadata), indent=1, default=_json_default)
    Path(path).write_text(text + "\n", encoding="utf-8")


def from_dict(cls: type, doc: Any, source: str = "<dict>") -> Any:
    """Rebuild a model of class ``cls`` from :func:`to_dict` output; errors name ``source``."""

    def fail(what: str) -> ANFISFormatError:
        return ANFISFormatError(f"{source}: {what}")

    if not isinstance(doc, dict):
        raise fail(f"expected a JSON object, got {type(doc).__name__}")
    if doc.get("format") != FORMAT_NAME:
        raise fail(f"'format' must be {FORMAT_NAME!r}, got {doc.get('format')!r}")
    if doc.get("format_version") != FORMAT_VERSION:
        raise fail(f"unsupported format_version {doc.get('format_version')!r}; this reader supports {FORMAT_VERSION}")
    for key in ("mf_type", "inputs", "consequents"):
        if key not in doc:
            raise fail(f"missing field {key!r}")
    inputs = doc["inputs"]
    if not isinstance(inputs, list) or not inputs or not all(isinstance(e, dict) for e in inputs):
        raise fail("'inputs' must be a non-empty list of objects with 'centers' and 'widths'")
    metadata = doc.get("metadata", {})
    if not isinstance(metadata, dict):
        raise fail("'metadata' must be an object")
    output = doc.get("output", {})
    try:
        return cls(
            [e["centers"] for e in inputs],
            [e["widths"] for e in inputs],
            doc["consequents"],
            mf_type=doc["mf_type"],
            slopes=[e["slopes"] for e in inputs] if doc["mf_type"] == "bell" else None,
            input_names=[e.get("name", f"x{i}") for i, e in enumerate(inputs)],
            output_name=output.get("name", "y") if isinstance(output, dict) else "y",
            metadata=metadata,
        )
    except KeyError as exc:
        raise fail(f"an input is missing field {exc.args[0]!r}") from None
    except (ValueError, TypeError) as exc:
        raise fail(str(exc)) from None


def load(cls: type, path: str | Path) -> Any:
    """Read a file written by :func:`save` into a model of class ``cls``.

    Raises:
        ANFISFormatError: If ``path`` does not exist or cannot be read, is not
            valid JSON, of another format or version, or has inconsistent
            shapes or values.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ANFISFormatError(f"{path}: not a JSON file ({exc})") from None
    except OSError as exc:
        raise ANFISFormatError(f"{path}: cannot read the ANFIS file ({exc.strerror or exc})") from None
    return from_dict(cls, doc, source=str(path))


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"metadata value {value!r} of type {type(value).__name__} is not JSON-serialisable")
