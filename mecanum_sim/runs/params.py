"""Controller parameters as plain values: parameter files (written by ``mecanum-sim tune``) and tuner ranges.

The format is one JSON object::

    {"controller": "mpc",
     "params": {"weight_ratio_q": 41.3, "slack_weight_rho": 870.0, "prediction_horizon": 17},
     "tuned": {"tasks": [...], "seeds": [...], "budget": 60, "best_value": 1.9, "versions": {...}, ...}}

``params`` are :attr:`RolloutSpec.params <mecanum_sim.runs.experiments.RolloutSpec.params>`
(the names :func:`~mecanum_sim.runs.factories.controller_parameters` lists);
``tuned`` is the study's record and optional, so a hand-written file is a
parameter file too. Reading a file checks its names and builds the controller
once on the kinematic Path I, so an out-of-range value fails before any run.
``rollout --params FILE``, ``compare --params FILE`` (an extra arm) and
``evaluate CONTROLLER@FILE`` read them through this module. :func:`search_space`
gives a controller's tuner ranges with a user's overrides checked.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any

from mecanum_sim.errors import ConfigError
from mecanum_sim.io.files import write_json_atomic
from mecanum_sim.runs.experiments import RolloutSpec, make_controller, make_env
from mecanum_sim.runs.factories import CONTROLLERS, check_names, controller_parameters, tunable

__all__ = [
    "ParamFile",
    "agent_params",
    "controller_and_params",
    "integer_range",
    "read_params",
    "search_space",
    "tuned_arms",
    "write_params",
]

_KEYS = ("controller", "params", "tuned")


@dataclass(frozen=True)
class ParamFile:
    """A parameter file's content.

    Attributes:
        controller: The registered controller the parameters are for.
        params: Keyword parameters, plain JSON scalars.
        tuned: The tuning study's record (tasks, seeds, budget, best value, versions), or None.
        file: Where it was read from.
    """

    controller: str
    params: dict[str, Any]
    tuned: dict | None
    file: str

    @property
    def label(self) -> str:
        """``<controller>@<file stem>``: the arm or agent name of these parameters."""
        return f"{self.controller}@{FilePath(self.file).stem}"


def _scalar(value: Any) -> bool:
    return isinstance(value, (bool, int, str)) or (isinstance(value, float) and math.isfinite(value))


def check_params(controller: str, params: Mapping[str, Any], where: str = "parameters") -> None:
    """Raise :class:`ConfigError` unless ``controller`` takes every name of ``params`` with these values.

    The values are checked by building the controller on the kinematic Path I
    (its own range checks), the names against :func:`controller_parameters`.
    """
    if controller not in CONTROLLERS:
        raise ConfigError(f"{where}: unknown controller {controller!r}; valid: {', '.join(CONTROLLERS.names())}")
    if not isinstance(params, Mapping) or not all(isinstance(k, str) and _scalar(v) for k, v in params.items()):
        raise ConfigError(f"{where}: 'params' must map names to numbers, booleans or strings, got {params!r}")
    try:
        check_names(controller, params, controller_parameters(controller))
        spec = RolloutSpec(
            path="circle", controller=controller, backend="kinematic", disturbance=None, params=dict(params)
        )
        make_controller(spec, make_env(spec))
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def read_params(file: str | os.PathLike, controller: str | None = None) -> ParamFile:
    """Read and check a parameter file; ``controller``: the controller it must be for (None: any).

    Raises:
        ConfigError: The file is missing or not the format above, is for another
            controller, or names a parameter or value the controller refuses.
    """
    where = f"parameter file {str(file)!r}"
    try:
        doc = json.loads(FilePath(file).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{where} does not exist; write one with `mecanum-sim tune`") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ConfigError(f"{where} is not readable JSON ({type(exc).__name__}: {exc})") from None
    if not isinstance(doc, dict) or not {"controller", "params"} <= set(doc) or not set(doc) <= set(_KEYS):
        got = sorted(doc) if isinstance(doc, dict) else type(doc).__name__
        raise ConfigError(f"{where} must be a JSON object with keys controller, params and optionally tuned; got {got}")
    if controller is not None and doc["controller"] != controller:
        raise ConfigError(f"{where} is for controller {doc['controller']!r}, not {controller!r}")
    check_params(doc["controller"], doc["params"], where)
    tuned = doc.get("tuned")
    if tuned is not None and not isinstance(tuned, dict):
        raise ConfigError(f"{where}: 'tuned' must be a JSON object (the study's record) or absent")
    return ParamFile(doc["controller"], dict(doc["params"]), tuned, str(file))


def write_params(file: str | os.PathLike, controller: str, params: Mapping[str, Any], tuned: dict | None) -> None:
    """Check ``params`` for ``controller`` and write them as a parameter file, atomically."""
    check_params(controller, params)
    doc = {"controller": controller, "params": dict(params), **({"tuned": tuned} if tuned is not None else {})}
    write_json_atomic(file, doc, "parameter file")


def search_space(controller: str, overrides: Mapping[str, tuple[float, float]] | None = None) -> dict:
    """The tuner's ranges of ``controller`` with ``overrides`` ``name -> (low, high)`` (log scale and kind kept).

    Raises:
        ConfigError: No tuner ranges, an unknown name, or an empty or invalid range.
    """
    space = tunable(controller)
    if not space:
        have = [n for n in CONTROLLERS if tunable(n)]
        raise ConfigError(f"controller {controller!r} has no tunable parameters; tunable: {', '.join(have)}")
    for name, (low, high) in (overrides or {}).items():
        if name not in space:
            raise ConfigError(f"unknown parameter {name!r} of {controller!r} in the space; valid: {', '.join(space)}")
        if integer_range(*space[name][:2]):
            if not float(low).is_integer() or not float(high).is_integer():
                raise ConfigError(f"{name} is an integer parameter: its range needs integers, got {low:g}:{high:g}")
            low, high = int(low), int(high)
        space[name] = (low, high, space[name][2])
    for name, (low, high, log) in space.items():
        if not (math.isfinite(low) and math.isfinite(high) and low < high) or (log and low <= 0):
            need = "0 < low < high (log scale)" if log else "low < high"
            raise ConfigError(f"empty or invalid range {low:g}:{high:g} of {name}; it needs {need}")
    return space


def integer_range(*bounds) -> bool:
    """Whether a tuner range's bounds are integers (an integer parameter)."""
    return all(isinstance(v, int) and not isinstance(v, bool) for v in bounds)


def controller_and_params(controller: str | None, file: str | None, default: str) -> tuple[str, dict]:
    """``--controller`` and ``--params FILE`` as (controller, parameters): the file's controller unless one is named."""
    if file is None:
        return controller or default, {}
    loaded = read_params(file, controller)
    return loaded.controller, loaded.params


def agent_params(agent: str) -> ParamFile | None:
    """The parameter file of an agent string ``CONTROLLER@FILE`` (e.g. ``mpc@tuned.json``), None for any other agent."""
    controller, at, file = agent.partition("@")
    if not at or controller not in CONTROLLERS:
        return None
    return read_params(file, controller)


def tuned_arms(files: Iterable[str], seeds: Sequence[int]) -> tuple[list, list[str]]:
    """An ensemble arm per parameter file, labelled ``<controller>@<file stem>``, and notes on seeds tuned and scored.

    Args:
        files: Parameter files.
        seeds: The seeds the arms will be scored on; a file tuned on one of them gets a note
            (its numbers are then not held-out).

    Returns:
        The :class:`~mecanum_sim.runs.ensemble.Arm` of each file and the notes to print.
    """
    from mecanum_sim.runs.ensemble import Arm

    loaded = [read_params(f) for f in files]
    labels = [p.label for p in loaded]
    twice = sorted({label for label in labels if labels.count(label) > 1})
    if twice:
        raise ConfigError(f"--params: two files give the arm {twice[0]!r}; give each parameter file its own name")
    notes = []
    for p in loaded:
        shared = sorted(set((p.tuned or {}).get("seeds", ())) & set(seeds))
        if shared:
            notes.append(
                f"note: {p.file} was tuned on seeds {', '.join(map(str, shared))}, which are scored here too: "
                "its numbers are not held-out (tune on other seeds with --seeds A:B)"
            )
    arms = [Arm(p.label, p.controller, params=tuple(sorted(p.params.items()))) for p in loaded]
    return arms, notes
