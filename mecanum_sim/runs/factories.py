"""The project's controllers as registry entries: name -> factory ``(spec, env) -> controller``.

A factory gets the :class:`~mecanum_sim.runs.experiments.RolloutSpec` (q, ANFIS file,
q range, MPC overrides) and the env, and hands the controller only plain
values read from the env's :class:`~mecanum_sim.physics.robot.RobotSpec`: the
wheel-to-body matrix, the wheel-speed limit (the actuators' ``ctrlrange``)
and the control period. A new controller is one more ``CONTROLLERS.register``.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path as FilePath

from mecanum_sim.errors import ConfigError
from mecanum_sim.registry import CONTROLLERS

__all__ = ["CONTROLLERS", "default_anfis_file", "file_sha256", "mpc_config"]


def mpc_config(spec, env):
    """The MPC settings of ``spec`` for ``env``: its period and wheel-speed limit, plus the spec's overrides."""
    from controllers import MPCConfig
    from controllers.types import ControllerError

    try:
        return MPCConfig(control_period_s=env.control_period, u_max=env.robot.wheel_speed_max, **spec.mpc)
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


def _mpc(spec, env):
    from controllers import MPCController

    q = spec.q if spec.q is not None else env.path.default_q
    return MPCController(env.robot.wheel_to_body, replace(mpc_config(spec, env), weight_ratio_q=float(q)))


def _anfis_mpc(spec, env):
    from controllers.anfis import ANFIS, ANFISFormatError
    from controllers.anfis_mpc import ANFISMPCController
    from controllers.types import ControllerError

    config = mpc_config(spec, env)
    file = FilePath(spec.anfis) if spec.anfis is not None else default_anfis_file(str(spec.path))
    if not file.is_file():
        raise ConfigError(
            f"ANFIS file {str(file)!r} does not exist; train one with `mecanum-sim train-anfis` or pass --anfis FILE"
        )
    expected = getattr(spec, "anfis_sha256", None)
    if expected is not None and file_sha256(file) != expected:
        raise ConfigError(
            f"ANFIS file {str(file)!r} has changed since this rollout was specified (sha256 {file_sha256(file)[:12]}..., "
            f"expected {expected[:12]}...); specify the rollouts again with the file as it is now"
        )
    try:
        anfis = ANFIS.load(file)
    except ANFISFormatError as exc:
        raise ConfigError(str(exc)) from None
    q_range = spec.q_range if spec.q_range is not None else env.path.q_range
    try:
        return ANFISMPCController(env.robot.wheel_to_body, anfis, q_range, config)
    except ControllerError as exc:
        raise ConfigError(str(exc)) from None


def _feedforward(spec, env):
    from controllers.feedforward import FeedForwardController

    return FeedForwardController(env.robot.wheel_to_body, env.control_period, env.robot.wheel_speed_max)


def _zero(spec, env):
    from controllers.zero import ZeroController

    return ZeroController(env.robot.n_wheels, env.control_period)


if "mpc" not in CONTROLLERS:
    CONTROLLERS.register("anfis-mpc", _anfis_mpc, "the paper's ANFIS-MPC: q picked online by the trained ANFIS")
    CONTROLLERS.register("mpc", _mpc, "the fixed-weight MPC (the paper's traditional MPC), q from --q or the path's")
    CONTROLLERS.register("feedforward", _feedforward, "open loop: the reference's chord input, no feedback")
    CONTROLLERS.register("zero", _zero, "baseline: every wheel at 0 rad/s")
