"""The project's controllers as registry entries: name -> factory ``(spec, env) -> controller``.

A factory reads the :class:`~mecanum_sim.runs.experiments.RolloutSpec` and
hands the controller only plain values of the env's
:class:`~mecanum_sim.physics.robot.RobotSpec`: the wheel-to-body matrix, the
wheel-speed limit (the actuators' ``ctrlrange``) and the control period. The
project's factories are :class:`ControllerFactory` objects: they also name
the controller's keyword parameters (what a parameter file may set) and the
tuner's search ranges, ``name -> (low, high, log)``, integer bounds marking
an integer parameter. A new controller is one more ``CONTROLLERS.register``.
"""

from __future__ import annotations

import dataclasses
import inspect
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path as FilePath
from typing import Any

from mecanum_sim.errors import ConfigError
from mecanum_sim.registry import CONTROLLERS

__all__ = [
    "ANFIS_MPC_TUNABLE",
    "CONTROLLERS",
    "MPC_TUNABLE",
    "ControllerFactory",
    "check_names",
    "controller_parameters",
    "default_anfis_file",
    "file_sha256",
    "mpc_config",
    "tunable",
]

#: Tuner ranges of the fixed-weight MPC: q (Eq. 30), the slack weight rho, N_p.
MPC_TUNABLE: dict[str, tuple[float, float, bool]] = {
    "weight_ratio_q": (1.0, 1000.0, True),
    "slack_weight_rho": (1.0, 1e5, True),
    "prediction_horizon": (3, 30, False),
}
#: Tuner ranges of ANFIS-MPC: the q range its ANFIS output is clipped to (disjoint, so low <= high) and rho.
ANFIS_MPC_TUNABLE: dict[str, tuple[float, float, bool]] = {
    "q_low": (1.0, 20.0, True),
    "q_high": (20.0, 400.0, True),
    "slack_weight_rho": (1.0, 1e5, True),
}
#: MPCConfig fields the factories take from the env, never from parameters.
_FROM_ENV = ("control_period_s", "u_max")


@dataclass(frozen=True)
class ControllerFactory:
    """A registry factory that checks ``spec.params`` and passes them to ``build(spec, env, params)``.

    Attributes:
        build: Builds the controller from the spec, the env and the checked parameters.
        parameters: Returns the valid parameter names (imports the controller lazily).
        space: Returns the tuner's ranges ``name -> (low, high, log)``.
    """

    build: Callable[[Any, Any, dict], Any]
    parameters: Callable[[], tuple[str, ...]] = tuple
    space: Callable[[], Mapping[str, tuple[float, float, bool]]] = dict

    def __call__(self, spec, env):
        params = dict(spec.params)
        check_names(spec.controller, params, self.parameters())
        try:
            return self.build(spec, env, params)
        except _controller_error() as exc:
            raise ConfigError(str(exc)) from None


def _controller_error():
    from controllers.types import ControllerError

    return ControllerError


def check_names(controller: str, params: Mapping[str, Any], valid: tuple[str, ...]) -> None:
    """Raise :class:`ConfigError` naming the valid parameters if ``params`` has a name outside ``valid``."""
    unknown = ", ".join(map(repr, sorted(set(params) - set(valid))))
    if unknown and not valid:
        raise ConfigError(f"controller {controller!r} takes no parameters, got {unknown}")
    if unknown:
        raise ConfigError(f"unknown parameter {unknown} for controller {controller!r}; valid: {', '.join(valid)}")


def controller_parameters(name: str) -> tuple[str, ...]:
    """The parameter names controller ``name`` accepts in ``RolloutSpec.params`` (() for a plain-function factory)."""
    factory = CONTROLLERS.get(name)
    return factory.parameters() if isinstance(factory, ControllerFactory) else ()


def tunable(name: str) -> dict[str, tuple[float, float, bool]]:
    """The tuner's ranges of controller ``name``, ``{}`` if it has none."""
    factory = CONTROLLERS.get(name)
    return dict(factory.space()) if isinstance(factory, ControllerFactory) else {}


def _keywords(cls) -> tuple[str, ...]:
    """Keyword-only arguments of ``cls.__init__`` and, through ``**kwargs``, of its bases'."""
    names: list[str] = []
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        kinds = {p.name: p.kind for p in inspect.signature(klass.__init__).parameters.values()}
        names += [n for n, k in kinds.items() if k is inspect.Parameter.KEYWORD_ONLY and n not in names]
        if inspect.Parameter.VAR_KEYWORD not in kinds.values():
            break
    return tuple(names)


def _mpc_fields(*without: str) -> tuple[str, ...]:
    from controllers import MPCConfig

    return tuple(f.name for f in dataclasses.fields(MPCConfig) if f.name not in _FROM_ENV + without)


def mpc_config(spec, env, **params):
    """The MPC settings for ``env``: its period and wheel-speed limit, then ``spec.mpc`` and ``params``."""
    from controllers import MPCConfig
    from controllers.types import ControllerError

    twice = sorted(set(spec.mpc) & set(params))
    if twice:
        raise ConfigError(f"MPC setting {', '.join(twice)} given both as an option and as a controller parameter")
    try:
        return MPCConfig(control_period_s=env.control_period, u_max=env.robot.wheel_speed_max, **spec.mpc, **params)
    except TypeError as exc:
        raise ConfigError(f"unknown MPC setting in {sorted(spec.mpc)}: {exc}") from None
    except ControllerError as exc:
        raise ConfigError(str(exc)) from None


def file_sha256(file: str | os.PathLike) -> str:
    """sha256 (hex) of a file's bytes (e.g. the ANFIS file a rollout reads)."""
    import hashlib

    return hashlib.sha256(FilePath(file).read_bytes()).hexdigest()


def default_anfis_file(path_name: str) -> FilePath:
    """``models/anfis_<path>.json`` for the paper's paths, the circle's for any user path."""
    from mecanum_sim.physics.model import anfis_file
    from mecanum_sim.task.paths import PAPER_PATHS

    return anfis_file(path_name if path_name in PAPER_PATHS else "circle")


def _mpc(spec, env, params):
    from controllers import MPCController

    q = params.pop("weight_ratio_q", None)
    if q is not None and spec.q is not None:
        raise ConfigError(f"q given twice: q={spec.q:g} and the parameter weight_ratio_q={q!r}; give one")
    q = q if q is not None else spec.q if spec.q is not None else env.path.default_q
    return MPCController(env.robot.wheel_to_body, replace(mpc_config(spec, env, **params), weight_ratio_q=float(q)))


def _anfis_file(spec) -> FilePath:
    """The spec's ANFIS file, checked to exist and, when the spec carries a digest, to hold what it did."""
    file = FilePath(spec.anfis) if spec.anfis is not None else default_anfis_file(str(spec.path))
    if not file.is_file():
        raise ConfigError(
            f"ANFIS file {str(file)!r} does not exist; train one with `mecanum-sim train-anfis` or pass --anfis FILE"
        )
    expected = getattr(spec, "anfis_sha256", None)
    if expected is not None and file_sha256(file) != expected:
        raise ConfigError(
            f"ANFIS file {str(file)!r} has changed since this rollout was specified "
            f"(sha256 {file_sha256(file)[:12]}..., expected {expected[:12]}...); "
            "specify the rollouts again with the file as it is now"
        )
    return file


def _anfis_mpc(spec, env, params):
    from controllers.anfis import ANFIS, ANFISFormatError
    from controllers.anfis_mpc import ANFISMPCController

    bounds = {k: params.pop(k) for k in ("q_low", "q_high") if k in params}
    if bounds and spec.q_range is not None:
        raise ConfigError(f"q range given twice: --q-range and the parameters {', '.join(bounds)}; give one")
    config = mpc_config(spec, env, **params)
    try:
        anfis = ANFIS.load(_anfis_file(spec))
    except ANFISFormatError as exc:
        raise ConfigError(str(exc)) from None
    low, high = spec.q_range if spec.q_range is not None else env.path.q_range
    q_range = (bounds.get("q_low", low), bounds.get("q_high", high))
    return ANFISMPCController(env.robot.wheel_to_body, anfis, q_range, config)


def _feedforward(spec, env, params):
    from controllers.feedforward import FeedForwardController

    return FeedForwardController(env.robot.wheel_to_body, env.control_period, env.robot.wheel_speed_max)


def _zero(spec, env, params):
    from controllers.zero import ZeroController

    return ZeroController(env.robot.n_wheels, env.control_period)


def _tracker(module: str, cls: str) -> ControllerFactory:
    """The factory of a feedback baseline ``controllers.<module>.<cls>``: its keywords are its parameters."""

    def load():
        import importlib

        mod = importlib.import_module(f"controllers.{module}")
        return mod, getattr(mod, cls)

    def build(spec, env, params):
        return load()[1](env.robot.wheel_to_body, env.control_period, env.robot.wheel_speed_max, **params)

    return ControllerFactory(build, lambda: _keywords(load()[1]), lambda: load()[0].TUNABLE)


if "mpc" not in CONTROLLERS:
    CONTROLLERS.register(
        "anfis-mpc",
        ControllerFactory(
            _anfis_mpc, lambda: ("q_low", "q_high", *_mpc_fields("weight_ratio_q")), ANFIS_MPC_TUNABLE.copy
        ),
        "the paper's ANFIS-MPC: q picked online by the trained ANFIS",
    )
    CONTROLLERS.register(
        "mpc",
        ControllerFactory(_mpc, _mpc_fields, MPC_TUNABLE.copy),
        "the fixed-weight MPC (the paper's traditional MPC), q from --q or the path's",
    )
    CONTROLLERS.register(
        "feedforward", ControllerFactory(_feedforward), "open loop: the reference's chord input, no feedback"
    )
    CONTROLLERS.register("zero", ControllerFactory(_zero), "baseline: every wheel at 0 rad/s")
    CONTROLLERS.register(
        "pid", _tracker("pid", "PIDController"), "body-frame PID on the pose error with reference feed-forward"
    )
    CONTROLLERS.register(
        "fuzzy-pid", _tracker("fuzzy_pid", "FuzzyPIDController"), "PID with Kp, Ki scheduled by fuzzy rules on dl"
    )
    CONTROLLERS.register(
        "preview", _tracker("preview", "PreviewPointController"), "drives at a reference sample a few steps ahead"
    )
