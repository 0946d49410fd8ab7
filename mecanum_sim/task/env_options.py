"""Checks of the env's keyword arguments that go beyond one number: sensing, delay, action space, render mode.

Each function returns the checked value or raises a one-line :class:`~mecanum_sim.errors.ConfigError` naming
the argument, what was given and what is valid.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from dataclasses import replace
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces

from mecanum_sim.errors import ConfigError
from mecanum_sim.io.gl_backend import has_display
from mecanum_sim.physics.backends.faults import FaultLimits
from mecanum_sim.physics.disturbance import Disturbance
from mecanum_sim.physics.push import HOLD_FRACTION, MAX_FORCE_G, min_jerk
from mecanum_sim.physics.robot import RobotSpec
from mecanum_sim.sensing import FEEDBACK_MODES, SensorSpec
from mecanum_sim.task.validation import real_number

__all__ = [
    "ACTION_SPACES",
    "MAX_ACTUATION_DELAY_S",
    "action_box",
    "actuation_delay_steps",
    "check_feedback",
    "check_push_realisable",
    "check_render_mode",
    "episode_steps",
    "floor_friction",
    "read_sensor_file",
    "render_modes",
    "sensor_spec",
]

#: ``action_space`` values: wheel speeds [rad/s] in the ctrlrange, or [-1, 1] mapped onto it.
ACTION_SPACES = ("wheel_speed", "normalized")
#: Longest actuation delay [s].
MAX_ACTUATION_DELAY_S = 0.1


def render_modes() -> list[str]:
    """Render modes of this machine: ``"human"`` only where a window can open."""
    return ["rgb_array", "depth_array"] + (["human"] if has_display() else [])


def check_feedback(feedback: Any) -> str:
    """``feedback`` if it names an estimator of :data:`mecanum_sim.sensing.FEEDBACK_MODES`."""
    if not (isinstance(feedback, str) and feedback in FEEDBACK_MODES):
        raise ConfigError(f"unknown feedback {feedback!r}; valid: {', '.join(FEEDBACK_MODES)}")
    return feedback


def sensor_spec(sensors: Any, feedback: str, physics_dt_s: float, episode_s: float) -> SensorSpec:
    """The :class:`SensorSpec` of ``sensors`` (None: the defaults, a SensorSpec, a dict or a JSON file), validated.

    Raises:
        ConfigError: A bad spec, or sensors given with ``feedback="truth"`` (which reads no sensor).
    """
    if sensors is not None and feedback == "truth":
        raise ConfigError(
            f"sensors have no effect with feedback='truth'; "
            f"choose feedback {', '.join(FEEDBACK_MODES[1:])} or omit them"
        )
    if sensors is None:
        spec = SensorSpec()
    elif isinstance(sensors, SensorSpec):
        spec = sensors
    elif isinstance(sensors, dict):
        spec = SensorSpec.from_dict(sensors)
    elif isinstance(sensors, (str, os.PathLike)):
        spec = SensorSpec.from_dict(read_sensor_file(os.fspath(sensors)))
    else:
        raise ConfigError(f"sensors must be a SensorSpec, a dict, a JSON file name or None, got {sensors!r}")
    spec.validate(physics_dt_s, episode_s)
    return spec


def read_sensor_file(file: str) -> dict:
    """The JSON object of SensorSpec fields in ``file`` (one-line ConfigError if unreadable or not an object)."""
    try:
        with open(file, encoding="utf-8") as f:
            doc = json.load(f)
    except OSError as exc:
        raise ConfigError(f"cannot read the sensor file {file!r}: {exc.strerror or exc}") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise ConfigError(f"the sensor file {file!r} is not JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise ConfigError(f"the sensor file {file!r} must hold a JSON object of SensorSpec fields")
    return doc


def actuation_delay_steps(delay_s: Any, physics_dt_s: float) -> int:
    """The actuation delay [s] in physics steps; it must lie in [0, 0.1] s and be a multiple of the step."""
    delay = real_number(delay_s, "actuation_delay", "s")
    steps = round(delay / physics_dt_s)
    if not (0.0 <= delay <= MAX_ACTUATION_DELAY_S + 1e-12 and abs(steps * physics_dt_s - delay) <= 1e-9):
        raise ConfigError(
            f"actuation_delay = {delay_s!r} s is invalid; valid: 0 to {MAX_ACTUATION_DELAY_S:g} s, "
            f"a multiple of the physics step {physics_dt_s:g} s"
        )
    return int(steps)


def episode_steps(duration_s: float, control_period_s: float) -> int:
    """Whole control periods in ``duration_s`` [s]; a remainder is dropped with a :class:`UserWarning` saying so."""
    n = duration_s / control_period_s
    steps = math.floor(n + 1e-9)
    if abs(n - round(n)) > 1e-9 * max(n, 1.0):
        warnings.warn(
            f"duration {duration_s:g} s is not a multiple of the control period {control_period_s:g} s: "
            f"the episode runs {steps} periods ({steps * control_period_s:g} s)",
            UserWarning,
            stacklevel=4,  # the caller of MecanumTrackEnv(...)
        )
    return int(steps)


def action_box(action_space: Any, low: np.ndarray, high: np.ndarray) -> spaces.Box:
    """The Box of ``action_space``: the wheel-speed limits [rad/s], or [-1, 1] per wheel for ``"normalized"``."""
    if not (isinstance(action_space, str) and action_space in ACTION_SPACES):
        raise ConfigError(f"unknown action_space {action_space!r}; valid: {', '.join(ACTION_SPACES)}")
    if action_space == "normalized":
        return spaces.Box(-1.0, 1.0, shape=low.shape, dtype=np.float32)
    return spaces.Box(low=low.astype(np.float32), high=high.astype(np.float32), dtype=np.float32)


def check_render_mode(render_mode: Any) -> str | None:
    """``render_mode`` if this machine can render it (``"human"`` needs a display)."""
    modes = render_modes()
    if render_mode is None or render_mode in modes:
        return render_mode
    if render_mode == "human":
        raise ConfigError(
            'render_mode "human" opens a window and needs a display (DISPLAY or WAYLAND_DISPLAY); '
            'headless, use "rgb_array" or "depth_array"'
        )
    raise ConfigError(f"Unknown render_mode {render_mode!r}. Available: None, {', '.join(modes)}.")


def check_push_realisable(disturbance: Disturbance | None, randomization, robot: RobotSpec, model) -> None:
    """Refuse a pulse push (the nominal one, or the largest the randomisation draws) that cannot be realised.

    The guided pulse follows a minimum-jerk path over ``(1 - HOLD_FRACTION) pulse_s``: its peak speed
    (15/8 D / move_s) plus the robot's own top speed must stay below the overspeed fault limit, and its
    peak acceleration (10 / sqrt(3) D / move_s^2) below the planner's force bound of ``MAX_FORCE_G`` g.
    """
    if randomization.push_magnitude_m is not None:
        disturbance = replace(disturbance or Disturbance(0.2), displacement_m=randomization.push_magnitude_m[1])
    if disturbance is None or disturbance.mode == "jump":
        return
    dt = robot.timestep_s
    move_s = (1.0 - HOLD_FRACTION) * max(1, round(disturbance.pulse_s / dt)) * dt
    corners = np.array(np.meshgrid(*zip(robot.wheel_speed_low, robot.wheel_speed_high))).reshape(robot.n_wheels, -1)
    own = float(np.max(np.hypot(*(robot.wheel_to_body @ corners)[:2])))  # a convex norm peaks at a corner
    peak_speed = min_jerk(0.5 * move_s, move_s)[1]  # of the unit path [1/s]
    peak_acc = min_jerk((0.5 - 0.5 / math.sqrt(3.0)) * move_s, move_s)[2]  # [1/s^2]
    gravity = float(np.linalg.norm(model.opt.gravity)) or 9.81
    largest = min((FaultLimits().max_speed_mps - own) / peak_speed, MAX_FORCE_G * gravity / peak_acc)
    if disturbance.displacement_m > largest:
        raise ConfigError(
            f"push of {disturbance.displacement_m:g} m in a {disturbance.pulse_s:g} s pulse cannot be realised on "
            f"this chassis (overspeed or force bound); valid: displacement_m <= {largest:.3g} m for this pulse_s, "
            "a longer pulse_s or mode='jump'"
        )


def floor_friction(model: mujoco.MjModel) -> float | None:
    """Sliding friction of the geom named ``floor`` [-], or None if the model has none."""
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    return None if floor < 0 else float(model.geom_friction[floor, 0])
