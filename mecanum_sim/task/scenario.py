"""Seeded scenario randomisation: the seed draws each episode's start, push and physics.

A contact-rich MuJoCo run is one draw from a distribution (moving the start by
1e-9 m changes the tracking errors by tens of percent), so an episode is a
:class:`Scenario` drawn from a documented :class:`Randomization` with the
seed of ``env.reset(seed=...)``. The same seed gives a bit-identical episode,
different seeds give different ones, and what was drawn is in
``info["scenario"]`` at reset and in a recording's metadata.

Distribution (every draw independent and uniform on the stated interval):

* start pose: the nominal start plus ``U(-s, s)`` on x and y with
  ``s = start_position_m`` and ``U(-h, h)`` on phi with ``h = start_heading_rad``
  (Gymnasium's ``reset_noise_scale`` convention; on by default, 2 mm / 2 mrad);
* push (only if any push range is given): magnitude ``U(push_magnitude_m)``,
  direction angle ``U(push_direction_rad)`` from world +X, start ``U(push_time_s)``;
  an unset range keeps the env's nominal push value;
* floor friction ``U(floor_friction)``, payload on the chassis ``U(payload_kg)``
  [kg] with its centre of mass moved by ``U(-c, c)`` on x and y, ``c = com_offset_m``
  (the payload changes the mass, not the inertia tensor), wheel-speed limits
  scaled by ``U(wheel_speed_limit_scale)`` (the robot's real servos differ from
  its data sheet; controllers keep the nominal limits). These act on the
  ``mujoco`` backend; the kinematic model has no friction, mass or servo.

``Randomization.none()`` (or ``randomization="none"``) reproduces the paper's
deterministic start exactly. ``randomization="physical"`` (:meth:`Randomization.physical`) makes the seed
sample physics too: the default start noise, the floor friction in ``PHYSICAL_FRICTION_FACTOR`` x the
model's floor friction (clipped to the valid range), a payload ``U(PHYSICAL_PAYLOAD_KG)`` with its centre of
mass ``U(-c, c)``, ``c = PHYSICAL_COM_OFFSET_M``, and, when the env has a push, its direction
``U(-pi, pi)`` (magnitude and time kept). Sensor noise is drawn from the same seed in every mode
(``mecanum_sim.sensing``).
"""

from __future__ import annotations

import numbers
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from mecanum_sim.errors import ConfigError
from mecanum_sim.physics.disturbance import Disturbance
from mecanum_sim.physics.model import FLOOR_FRICTION_RANGE

__all__ = [
    "PHYSICAL_COM_OFFSET_M",
    "PHYSICAL_FRICTION_FACTOR",
    "PHYSICAL_PAYLOAD_KG",
    "Randomization",
    "Scenario",
    "draw_scenario",
    "parse_randomization",
]

Range = tuple[float, float]

#: ``randomization="physical"``: factor range on the model's floor friction [-].
PHYSICAL_FRICTION_FACTOR = (0.75, 1.25)
#: ``randomization="physical"``: payload range [kg] and half-width of its centre-of-mass offset [m].
PHYSICAL_PAYLOAD_KG = (0.0, 5.0)
PHYSICAL_COM_OFFSET_M = 0.05


def _check_range(name: str, value: Any, low: float, high: float) -> Range | None:
    if value is None:
        return None
    try:
        a, b = (float(v) if _is_number(v) else None for v in value)
    except (TypeError, ValueError):
        a = None
    if a is None or b is None:
        raise ConfigError(f"randomization {name} must be a (low, high) pair of numbers or None, got {value!r}.")
    if not (np.isfinite(a) and np.isfinite(b) and low <= a <= b <= high):
        raise ConfigError(f"randomization {name} must satisfy {low:g} <= low <= high <= {high:g}, got {value!r}.")
    return (a, b)


def _is_number(value: Any) -> bool:
    """A real number (numpy scalars included), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _check_scale(name: str, value: Any, high: float) -> float:
    if not _is_number(value) or not (0.0 <= value <= high):
        raise ConfigError(f"randomization {name} must be a number in [0, {high:g}], got {value!r}.")
    return float(value)


@dataclass(frozen=True)
class Randomization:
    """Ranges the seed draws an episode's scenario from (see the module docstring).

    Attributes:
        start_position_m: Half-width of the uniform start-position noise on x and y [m].
        start_heading_rad: Half-width of the uniform start-heading noise [rad].
        push_magnitude_m: Range of the push displacement [m], or None.
        push_direction_rad: Range of the push direction angle from world +X [rad], or None.
        push_time_s: Range of the push start time [s], or None.
        floor_friction: Range of the floor's sliding friction [-], or None.
        payload_kg: Range of a payload mass added to the chassis [kg], or None.
        com_offset_m: Half-width of the payload's centre-of-mass offset on x and y [m].
        wheel_speed_limit_scale: Range of the factor on the wheel-speed limits [-], or None.
    """

    start_position_m: float = 0.002
    start_heading_rad: float = 0.002
    push_magnitude_m: Range | None = None
    push_direction_rad: Range | None = None
    push_time_s: Range | None = None
    floor_friction: Range | None = None
    payload_kg: Range | None = None
    com_offset_m: float = 0.0
    wheel_speed_limit_scale: Range | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "start_position_m", _check_scale("start_position_m", self.start_position_m, 0.5))
        object.__setattr__(self, "start_heading_rad", _check_scale("start_heading_rad", self.start_heading_rad, np.pi))
        object.__setattr__(self, "com_offset_m", _check_scale("com_offset_m", self.com_offset_m, 0.2))
        bounds = {
            "push_magnitude_m": (1e-3, 1.0),  # larger pushes tilt the chassis past the push planner's 10 deg limit
            "push_direction_rad": (-2 * np.pi, 2 * np.pi),
            "push_time_s": (0.0, 1e5),
            "floor_friction": FLOOR_FRICTION_RANGE,
            "payload_kg": (0.0, 100.0),
            "wheel_speed_limit_scale": (0.1, 2.0),
        }
        for name, (low, high) in bounds.items():
            object.__setattr__(self, name, _check_range(name, getattr(self, name), low, high))

    @classmethod
    def none(cls) -> Randomization:
        """No randomisation: the nominal (paper's) scenario for every seed."""
        return cls(start_position_m=0.0, start_heading_rad=0.0)

    @classmethod
    def physical(cls, floor_friction: float, pushed: bool) -> Randomization:
        """Start noise plus physics (module docstring) around the model's ``floor_friction`` [-].

        Args:
            floor_friction: The model's floor friction [-].
            pushed: Whether the env has a push whose direction to draw.
        """
        low, high = FLOOR_FRICTION_RANGE
        band = tuple(min(max(f * floor_friction, low), high) for f in PHYSICAL_FRICTION_FACTOR)
        return cls(
            push_direction_rad=(-np.pi, np.pi) if pushed else None,
            floor_friction=band,
            payload_kg=PHYSICAL_PAYLOAD_KG,
            com_offset_m=PHYSICAL_COM_OFFSET_M,
        )

    def check_push_window(self, episode_s: float, pulse_s: float) -> None:
        """Refuse push times whose ``pulse_s`` [s] pulse would not end by ``episode_s`` [s], the last sample."""
        window = self.push_time_s
        if window is not None and window[1] + pulse_s > episode_s + 1e-9:
            raise ConfigError(
                f"randomization push_time_s {window} reaches past the {episode_s:g} s episode "
                f"(a {pulse_s:g} s pulse must end by then); "
                f"give times up to {episode_s - pulse_s:g} s."
            )

    @property
    def randomizes_push(self) -> bool:
        return any(r is not None for r in (self.push_magnitude_m, self.push_direction_rad, self.push_time_s))


def parse_randomization(spec: Any, floor_friction: float | None = None, pushed: bool = False) -> Randomization:
    """``None`` / ``"default"`` (start noise only), ``"none"``, ``"physical"``, a dict of fields, or a Randomization.

    Args:
        spec: What to draw.
        floor_friction: The model's floor friction [-] (``"physical"`` draws around it), or None without a floor.
        pushed: Whether the env has a push (``"physical"`` draws its direction).
    """
    if spec is None or (isinstance(spec, str) and spec == "default"):
        return Randomization()
    if isinstance(spec, Randomization):
        return spec
    if isinstance(spec, str) and spec == "none":
        return Randomization.none()
    if isinstance(spec, str) and spec == "physical":
        if floor_friction is None:
            raise ConfigError(
                "randomization 'physical' draws the floor friction: the model needs a geom named 'floor'."
            )
        return Randomization.physical(floor_friction, pushed)
    if isinstance(spec, dict):
        valid = [f.name for f in fields(Randomization)]
        unknown = sorted(set(spec) - set(valid), key=str)
        if unknown:
            raise ConfigError(f"unknown randomization field(s) {unknown}; valid: {', '.join(valid)}.")
        return Randomization(**spec)
    raise ConfigError(
        "randomization must be 'default', 'none', 'physical', a dict of Randomization fields or a Randomization, "
        f"got {spec!r}."
    )


@dataclass(frozen=True)
class Scenario:
    """What one episode's seed drew.

    Attributes:
        seed: The seed of ``reset`` (None if the env was reset without one).
        initial_pose: Start pose [m, m, rad].
        disturbance: The push, or None.
        floor_friction: Floor sliding friction [-], or None for the model's.
        payload_kg: Added payload [kg].
        com_offset_m: Payload centre-of-mass offset (x, y) [m].
        wheel_speed_limit_scale: Factor on the wheel-speed limits [-].
    """

    seed: int | None
    initial_pose: tuple[float, float, float]
    disturbance: Disturbance | None
    floor_friction: float | None = None
    payload_kg: float = 0.0
    com_offset_m: tuple[float, float] = (0.0, 0.0)
    wheel_speed_limit_scale: float = 1.0

    def to_dict(self) -> dict:
        doc = asdict(self)
        doc["disturbance"] = None if self.disturbance is None else self.disturbance.describe()
        return doc


def _uniform(rng: np.random.Generator, r: Range | None, default):
    return default if r is None else float(rng.uniform(r[0], r[1]))


def _lerp(r: Range | None, u: float, default: float) -> float:
    """The point ``u`` in [0, 1] of the way through ``r``, or ``default`` if there is no range."""
    return default if r is None else float(r[0] + u * (r[1] - r[0]))


def draw_scenario(
    randomization: Randomization,
    rng: np.random.Generator,
    seed: int | None,
    initial_pose: np.ndarray,
    disturbance: Disturbance | None,
) -> Scenario:
    """Draw one episode's scenario around the nominal ``initial_pose`` and ``disturbance``.

    The draws happen in a fixed order (pose, push, friction, payload, limits) so a
    given seed gives the same scenario whatever ranges are unset.
    """
    r = randomization
    noise = rng.uniform(-1.0, 1.0, size=3) * np.array([r.start_position_m, r.start_position_m, r.start_heading_rad])
    pose = tuple(float(v) for v in np.asarray(initial_pose, dtype=float) + noise)
    push_draws = rng.uniform(size=3)  # always drawn, so the later draws do not depend on the push ranges
    if r.randomizes_push:
        base = disturbance if disturbance is not None else Disturbance(displacement_m=0.2)
        angle = _lerp(r.push_direction_rad, push_draws[1], float(np.arctan2(base.direction[1], base.direction[0])))
        disturbance = replace(
            base,
            displacement_m=_lerp(r.push_magnitude_m, push_draws[0], base.displacement_m),
            time_s=_lerp(r.push_time_s, push_draws[2], base.time_s),
            direction=(float(np.cos(angle)), float(np.sin(angle))),
        )
    friction = _uniform(rng, r.floor_friction, None)
    payload = _uniform(rng, r.payload_kg, 0.0)
    com = tuple(float(v) for v in rng.uniform(-1.0, 1.0, size=2) * r.com_offset_m)
    scale = _uniform(rng, r.wheel_speed_limit_scale, 1.0)
    return Scenario(seed, pose, disturbance, friction, payload, com, scale)
