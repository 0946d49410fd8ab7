"""The ANFIS parameter file (format ``mecanum-sim-anfis`` version 1, readable JSON), its writer and checked reader.

A document holds ``mf_type``, one entry per input (``name``, ``centers``, ``widths``, for bell MFs ``slopes``), the
``output`` name, the ``consequents`` (one row ``[p_1 .. p_d, s]`` per rule, grid in C order) and ``metadata``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from controllers.anfis.parameters import MF_TYPES, check_input_range, short_repr
from controllers.types import ControllerError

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
    """A model of class ``cls`` from :func:`to_dict` output; ANFISFormatError ``"<source>: <field> ..."`` if wrong."""
    fields = _Reader(source).document(doc)
    try:
        model = cls(**fields)
    except (ValueError, TypeError) as exc:
        raise ANFISFormatError(f"{source}: {exc}") from None
    if "input_range" in model.metadata:
        try:
            check_input_range(model.metadata["input_range"], model.n_inputs)
        except ValueError as exc:
            raise ANFISFormatError(f"{source}: metadata.{exc}") from None
    return model


def load(cls: type, path: str | Path) -> Any:
    """Read a file written by :func:`save` into a model of class ``cls`` (ANFISFormatError naming the file)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ANFISFormatError(f"{path}: not a JSON file ({exc})") from None
    except RecursionError:
        raise ANFISFormatError(
            f"{path}: not a readable JSON file (nested deeper than the JSON reader allows)"
        ) from None
    except OSError as exc:
        raise ANFISFormatError(f"{path}: cannot read the ANFIS file ({exc.strerror or exc})") from None
    return from_dict(cls, doc, source=str(path))


class _Reader:
    """Checks the JSON types of a document's fields; each failure names the source and the field."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, field: str, what: str) -> ANFISFormatError:
        return ANFISFormatError(f"{self.source}: {field} {what}")

    def document(self, doc: Any) -> dict[str, Any]:
        """The constructor's keyword arguments from a format-1 document."""
        if not isinstance(doc, dict):
            raise ANFISFormatError(f"{self.source}: expected a JSON object, got {type(doc).__name__}")
        if doc.get("format") != FORMAT_NAME:
            raise self.fail("'format'", f"must be {FORMAT_NAME!r}, got {short_repr(doc.get('format'))}")
        if doc.get("format_version") != FORMAT_VERSION or isinstance(doc.get("format_version"), bool):
            raise ANFISFormatError(
                f"{self.source}: unsupported format_version {short_repr(doc.get('format_version'))}; "
                f"this reader supports {FORMAT_VERSION}"
            )
        for key in ("mf_type", "inputs", "consequents"):
            if key not in doc:
                raise ANFISFormatError(f"{self.source}: missing field {key!r}")
        mf_type = doc["mf_type"]
        if not isinstance(mf_type, str):
            raise self.fail("mf_type", f"must be a string (one of {', '.join(MF_TYPES)}), got {short_repr(mf_type)}")
        inputs = doc["inputs"]
        if not isinstance(inputs, list) or not inputs or not all(isinstance(e, dict) for e in inputs):
            raise self.fail("'inputs'", "must be a non-empty list of objects with 'centers' and 'widths'")
        metadata = doc.get("metadata", {})
        if not isinstance(metadata, dict):
            raise self.fail("'metadata'", "must be an object")
        output = doc.get("output", {})
        if not isinstance(output, dict) or not isinstance(output.get("name", "y"), str):
            raise self.fail("'output'", f"must be an object with a string 'name', got {short_repr(output)}")
        keys = ("centers", "widths", "slopes") if mf_type == "bell" else ("centers", "widths")
        per_input = [[self.numbers(entry, key, f"inputs[{i}].{key}") for key in keys] for i, entry in enumerate(inputs)]
        names = [entry.get("name", f"x{i}") for i, entry in enumerate(inputs)]
        for i, name in enumerate(names):
            if not isinstance(name, str):
                raise self.fail(f"inputs[{i}].name", f"must be a string, got {short_repr(name)}")
        return dict(
            centers=[p[0] for p in per_input],
            widths=[p[1] for p in per_input],
            consequents=self.rows(doc["consequents"], "consequents"),
            mf_type=mf_type,
            slopes=[p[2] for p in per_input] if mf_type == "bell" else None,
            input_names=names,
            output_name=output.get("name", "y"),
            metadata=metadata,
        )

    def numbers(self, entry: dict, key: str, field: str) -> list:
        """``entry[key]``, a non-empty list of JSON numbers."""
        if key not in entry:
            raise ANFISFormatError(f"{self.source}: an input is missing field {key!r} ({field})")
        values = entry[key]
        if not isinstance(values, list) or not values:
            raise self.fail(field, f"must be a non-empty list of numbers, got {short_repr(values)}")
        for j, v in enumerate(values):
            if not _is_number(v):
                raise self.fail(f"{field}[{j}]", f"must be a number, got {short_repr(v)}")
        return values

    def rows(self, values: Any, field: str) -> list:
        """A non-empty list of equally long lists of JSON numbers (one row per rule)."""
        if not isinstance(values, list) or not values or not all(isinstance(r, list) for r in values):
            raise self.fail(field, f"must be a list of rows [p_1 .. p_d, s], one per rule, got {short_repr(values)}")
        for i, row in enumerate(values):
            for j, v in enumerate(row):
                if not _is_number(v):
                    raise self.fail(f"{field}[{i}][{j}]", f"must be a number, got {short_repr(v)}")
        return values


def _is_number(value: Any) -> bool:
    """A JSON number (bool is an int subtype in Python, but true/false are not numbers)."""
    return type(value) is int or type(value) is float


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"metadata value {value!r} of type {type(value).__name__} is not JSON-serialisable")
