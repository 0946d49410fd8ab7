"""Checks of user values shared by the env and the scenario code: one message style everywhere."""

from __future__ import annotations

from typing import Any

import numpy as np

from mecanum_sim.errors import ConfigError
from mecanum_sim.physics.disturbance import Disturbance, check_push_fits, parse_disturbance
from mecanum_sim.task.paths import Path

#: Sentinel default of ``disturbance``: the paper's push for the chosen path.
PAPER_DISTURBANCE = "paper"
#: Longest episode in control periods (the env's and the MPC's reference tables are allocated up front).
MAX_EPISODE_STEPS = 20_000


def real_number(value: Any, name: str, unit: str) -> float:
    """``value`` as a finite float, or a ConfigError naming it (no bools, strings, None or complex)."""
    if isinstance(value, (bool, str, bytes, complex)) or value is None or np.iscomplexobj(value):
        raise ConfigError(f"{name} must be a real number [{unit}], got {value!r}.")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a real number [{unit}], got {value!r}.") from None
    if not np.isfinite(number):
        raise ConfigError(f"{name} must be finite [{unit}], got {value!r}.")
    return number


def pose3(pose: Any, name: str) -> np.ndarray:
    """``pose`` as 3 finite floats [x m, y m, phi rad], or a ConfigError naming it."""
    try:
        arr = (
            np.asarray(pose, dtype=float) if not isinstance(pose, (str, bytes)) and not np.iscomplexobj(pose) else None
        )
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be 3 finite numbers [x m, y m, phi rad], got {pose!r}.")
    return arr.copy()


def episode_duration(duration: float, T: float, path: Path) -> float:
    """``duration`` [s] if it spans 1 to MAX_EPISODE_STEPS control periods and stays within the path's time span."""
    if duration < T:
        raise ConfigError(f"duration must be at least one control period ({T} s), got {duration!r}.")
    if duration / T > MAX_EPISODE_STEPS + 1e-9:
        raise ConfigError(
            f"duration {duration:g} s is {duration / T:.0f} control periods; at most {MAX_EPISODE_STEPS} "
            f"({MAX_EPISODE_STEPS * T:g} s at T = {T:g} s) are allowed (tables are allocated up front)."
        )
    span = path.time_span
    if span is not None and duration > span[1] + 1e-9:
        raise ConfigError(
            f"duration {duration:g} s runs past the end of path {path.name!r}, which covers "
            f"t = {span[0]:g}..{span[1]:g} s; give a duration <= {span[1]:g} s or a longer path."
        )
    return duration


def episode_disturbance(
    disturbance: object, path: Path, duration: float, episode_s: float, timestep_s: float, control_period_s: float
) -> Disturbance | None:
    """The push of an episode: ``"paper"`` is the path's (dropped if the episode ends first); others are parsed.

    A push that starts must complete by ``episode_s`` [s], the end of the last control period.
    """
    paper = isinstance(disturbance, str) and disturbance == PAPER_DISTURBANCE
    if paper:
        disturbance = path.default_disturbance_m or None
    resolved = parse_disturbance(disturbance)
    if paper and resolved is not None and resolved.time_s >= duration:
        return None  # the paper's push (t = 10 s) is not part of a shorter episode
    if resolved is not None and resolved.time_s >= duration:
        raise ConfigError(
            f"disturbance at t = {resolved.time_s:g} s is not within the {duration:g} s episode; "
            "give a time < duration or disturbance=None."
        )
    check_push_fits(resolved, episode_s, timestep_s, control_period_s)
    return resolved


def wheel_command(action: Any, n_wheels: int, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """``action`` as ``n_wheels`` finite wheel speeds [rad/s] clipped to [low, high], else a ValueError saying why."""
    if np.iscomplexobj(action):
        raise ValueError(f"Action must be {n_wheels} real wheel speeds [rad/s], got complex values {action!r}.")
    try:
        a = np.asarray(action, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"Action must be {n_wheels} wheel speeds [rad/s], got {action!r}.") from None
    if a.shape != (n_wheels,):
        raise ValueError(f"Action must have shape ({n_wheels},) (wheel speeds [rad/s]), got shape {a.shape}.")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"Action must be finite, got {a}.")
    return np.clip(a, low, high)
