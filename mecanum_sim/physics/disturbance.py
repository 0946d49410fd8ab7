"""The paper's push disturbance: what is asked for, and what was realised.

The paper (Sec. 4.2) displaces the robot by 0.2 m (Path I) or 0.1 m (Path II)
in world X at t = 10 s: an instantaneous jump of its ideal model.

**One meaning on both backends.** The requested displacement is that of P (the
chassis origin) relative to the unpushed counterfactual (the same run with the
same wheel commands and no push), measured where the push has ended: for a
pulse at ``time_s + pulse_s`` (:attr:`PushReport.end_time_s`), where the chassis
is released at rest relative to the counterfactual; for a jump, at the jump.
The kinematic backend always jumps exactly by the offset at ``time_s``, under
the same validity rules.

**Pulse (the default, MuJoCo).** A wrench on the chassis through
``xfrc_applied`` over ``pulse_s``, acting at the robot's centre of mass. A PID
(:class:`mecanum_sim.physics.push.Guide`) carries P relative to the
counterfactual along a minimum-jerk path of the requested length in the first
80 % of the pulse, holds it for the last 20 % and lets go. The push is planned
on a scratch copy of the state with the commands held
(:func:`mecanum_sim.physics.push.plan_push`, which predicts the outcome) and
applied live against a shadow of the counterfactual that takes the commands
actually given, so a controller that changes them during the pulse still gets
the request. ``mode="jump"`` is the paper's own disturbance in MuJoCo too: the
free joint's x, y jump by the offset, velocities unchanged.

**Heading kick.** The pulse pushes only in the plane, yet the chassis turns:
the floor holds it only through the four roller contacts below the centre of
mass, so accelerating it shifts the normal load between the wheels, and each
contact passes force only along its roller axis, with the full lever arm about
P. Reported as :attr:`PushReport.heading_kick_rad` (``info["push_heading_kick_rad"]``).
``pure_translation=True`` gives the paper's pure translation: the guide also
applies a yaw torque holding the counterfactual's heading. After the
measurement point a kicked chassis driven by the same wheel speeds travels in
a turned direction (:attr:`PushReport.drift_m`).

**Refused, never dropped** (:class:`~mecanum_sim.errors.ConfigError`, naming
the value and the valid range), when the push is made: fields out of range,
including a pulse larger than :func:`max_pulse_displacement_m` (beyond it the
pulse tilts the chassis past the planner's limit); and, against the episode, a
pulse that does not end by the episode's end, or a jump at or after it
(:func:`check_push_fits`). What the planner still refuses when the push starts
(a tilt past 10 deg, a physics fault or a miss beyond ``tolerance`` from an
unusual state) is an error of that step, never a silent change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from mecanum_sim.errors import ConfigError

__all__ = [
    "MAX_DISPLACEMENT_M",
    "MODES",
    "PULSE_FORCE_M_PER_S2",
    "PULSE_TILT_M_PER_S",
    "Disturbance",
    "PushReport",
    "check_push_fits",
    "jump_report",
    "max_pulse_displacement_m",
    "min_pulse_s",
    "parse_disturbance",
]

#: How a push is realised on the MuJoCo backend.
MODES = ("pulse", "jump")
#: Largest displacement of any push [m].
MAX_DISPLACEMENT_M = 2.0
#: A pulse realises up to this x pulse_s^2 within the force bound, with room for the guide's corrections [m/s^2].
PULSE_FORCE_M_PER_S2 = 16.0
#: A pulse realises up to this x pulse_s without tipping the chassis past the planner's limit [m/s].
PULSE_TILT_M_PER_S = 10.0 / 3.0


@dataclass(frozen=True)
class Disturbance:
    """A push of the chassis in the world plane.

    Attributes:
        displacement_m: Requested displacement of P relative to the unpushed run [m], in (0, 2].
        time_s: When the push starts [s] (the paper: 10 s).
        direction: Unit direction in the world plane (normalised here); the paper: +X.
        pulse_s: Duration of the force pulse on the MuJoCo backend [s], in [0.01, 1];
            the displacement is measured at its end.
        settle_s: How long after the pulse the plan keeps simulating to report the
            drift (:attr:`PushReport.drift_m`) [s], in [0, 2].
        tolerance: Largest accepted miss of the planned offset, relative to the
            displacement [-], in (0, 0.5); a plan that misses by more is refused.
        mode: ``"pulse"`` (default: a force pulse through ``xfrc_applied``) or
            ``"jump"`` (the paper's instantaneous translation of the free joint).
        pure_translation: Pulse only: also hold the heading of the unpushed run
            with a yaw torque, so the push does not turn the chassis (the paper's push).
    """

    displacement_m: float
    time_s: float = 10.0
    direction: tuple[float, float] = (1.0, 0.0)
    pulse_s: float = 0.3
    settle_s: float = 0.3
    tolerance: float = 0.02
    mode: str = "pulse"
    pure_translation: bool = False

    def __post_init__(self):
        def bad(name: str, valid: str):
            return ConfigError(f"Disturbance {name} must be {valid}, got {getattr(self, name)!r}.")

        if not _real(self.displacement_m) or not 0.0 < self.displacement_m <= MAX_DISPLACEMENT_M:
            raise bad("displacement_m", f"in (0, {MAX_DISPLACEMENT_M:g}] m")
        if not _real(self.time_s) or self.time_s < 0.0:
            raise bad("time_s", "a finite time >= 0 s")
        try:
            d = np.asarray(self.direction, dtype=float)
        except (TypeError, ValueError):
            d = np.zeros(0)
        if d.shape != (2,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-9:
            raise bad("direction", "a non-zero 2D vector (x, y)")
        object.__setattr__(self, "direction", tuple(float(v) for v in d / np.linalg.norm(d)))
        if not _real(self.pulse_s) or not 0.01 <= self.pulse_s <= 1.0:
            raise bad("pulse_s", "in [0.01, 1] s")
        if not _real(self.settle_s) or not 0.0 <= self.settle_s <= 2.0:
            raise bad("settle_s", "in [0, 2] s")
        if not _real(self.tolerance) or not 0.0 < self.tolerance < 0.5:
            raise bad("tolerance", "in (0, 0.5)")
        if self.mode not in MODES:
            raise bad("mode", " or ".join(repr(m) for m in MODES))
        if not isinstance(self.pure_translation, (bool, np.bool_)):
            raise bad("pure_translation", "True or False")
        largest = max_pulse_displacement_m(self.pulse_s)
        if self.mode == "pulse" and self.displacement_m > largest:
            raise ConfigError(
                f"Disturbance displacement_m must be in (0, {largest:.3g}] m for a pulse of pulse_s "
                f"{self.pulse_s:g} s, got {self.displacement_m!r} (a faster push tips the chassis); give pulse_s >= "
                f"{min_pulse_s(self.displacement_m):.3g} s for it, or mode='jump'."
            )

    @property
    def offset(self) -> np.ndarray:
        """The requested displacement vector in the world plane [m], shape (2,)."""
        return self.displacement_m * np.asarray(self.direction)

    @property
    def duration_s(self) -> float:
        """How long the push acts [s]: ``pulse_s`` for a pulse, 0 for a jump."""
        return self.pulse_s if self.mode == "pulse" else 0.0

    def describe(self) -> str:
        dx, dy = self.direction
        how = (
            "jump"
            if self.mode == "jump"
            else f"{self.pulse_s:g} s pulse" + (", pure translation" if self.pure_translation else "")
        )
        return f"{self.displacement_m:g} m along ({dx:.3g}, {dy:.3g}) at t = {self.time_s:g} s ({how})"


def max_pulse_displacement_m(pulse_s: float) -> float:
    """Largest displacement a pulse of ``pulse_s`` [s] realises from the states the suite reaches [m].

    Short pulses are bounded by the force (the path's acceleration grows as
    displacement / pulse_s^2), longer ones by the tilt of the chassis; within
    this bound the planner keeps both under its limits
    (``tests/test_disturbance.py`` plans pushes at the bound).
    """
    return min(MAX_DISPLACEMENT_M, PULSE_FORCE_M_PER_S2 * pulse_s * pulse_s, PULSE_TILT_M_PER_S * pulse_s)


def min_pulse_s(displacement_m: float) -> float:
    """The shortest pulse that realises ``displacement_m`` [m] (the inverse of :func:`max_pulse_displacement_m`) [s]."""
    return max(math.sqrt(displacement_m / PULSE_FORCE_M_PER_S2), displacement_m / PULSE_TILT_M_PER_S)


def _real(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool) and bool(np.isfinite(x))


def check_push_fits(
    disturbance: Disturbance | None, episode_s: float, timestep_s: float, control_period_s: float | None = None
) -> None:
    """Refuse a push that does not complete inside an episode that ends at ``episode_s`` [s].

    A jump must start before the end; a pulse must end by it (its last physics
    step of ``timestep_s`` [s] included), since the displacement is measured at
    its end. The rule is the same on both backends (the kinematic backend jumps
    instantly), so a scenario means the same on both.

    Args:
        disturbance: The push, or None.
        episode_s: When the episode's last control period ends [s].
        timestep_s: Physics timestep [s].
        control_period_s: If given, the message also names the shortest episode that fits.

    Raises:
        ConfigError: Naming the push time, when it would end, and the valid times.
    """
    d = disturbance
    if d is None:
        return
    end = d.time_s + d.duration_s
    fits = d.time_s < episode_s - 0.5 * timestep_s if d.mode == "jump" else end <= episode_s + 1e-9
    if fits:
        return
    latest = episode_s - d.duration_s
    if d.mode == "jump":
        what = f"the push (a jump) at t = {d.time_s:g} s is not before the episode's end at t = {episode_s:g} s"
        earlier = f"push at t < {episode_s:g} s"
    else:
        what = (
            f"the push at t = {d.time_s:g} s lasts until t = {end:g} s (its {d.pulse_s:g} s pulse; the displacement "
            f"is measured at its end), after the episode's end at t = {episode_s:g} s"
        )
        earlier = f"push at t <= {latest:g} s" if latest >= 0 else "give a shorter pulse_s"
    longer = ""
    if control_period_s:
        shortest = (
            (math.floor(d.time_s / control_period_s + 1e-9) + 1) * control_period_s
            if d.mode == "jump"
            else math.ceil(end / control_period_s - 1e-9) * control_period_s
        )
        longer = f" or run for >= {shortest:g} s"
    raise ConfigError(f"{what}; {earlier}{longer}, or disturbance=None.")


@dataclass(frozen=True)
class PushReport:
    """A planned (and then applied) push, and what it does.

    The outcome fields are measured in the plan's scratch simulation against the
    unpushed run with the same wheel commands, at the end of the pulse (the
    measurement point; for a jump, the jump itself).

    Attributes:
        time_s: Start of the push [s].
        peak_force_n: Largest force magnitude of the pulse [N] (0 for a jump).
        predicted_displacement_m: Realised displacement of P at the measurement point [m].
        requested_displacement_m: Displacement asked for [m].
        force: The force at its peak, world frame [N], shape (3,).
        direction: Unit push direction in the world plane.
        mode: ``"pulse"`` or ``"jump"``.
        offset: Requested displacement vector [m], shape (2,).
        predicted_offset: Realised displacement vector at the measurement point [m], shape (2,).
        heading_kick_rad: Heading change relative to the unpushed run at the measurement point [rad].
        residual_speed_mps: Speed of P relative to the unpushed run at the measurement point [m/s].
        drift_m: How far P moves relative to the unpushed run in the ``settle_s`` after
            the measurement point (commands held) [m].
        max_tilt_rad: Largest tilt of the chassis during the pulse and settle [rad].
        peak_torque_nm: Largest yaw torque of the pulse [N m] (pure translation's counter-torque).
        pure_translation: Whether the heading was held.
        timestep_s: Physics timestep the wrenches are for [s].
        wrenches: World-frame force and torque at the chassis body's centre of mass for
            every physics step of the pulse [N, N m], shape (pulse_steps, 6).
        cpu_time_s: CPU time the plan took [s].
        guide: The pulse's guide (:class:`mecanum_sim.physics.push.Guide`; None for a jump), for
            :func:`mecanum_sim.physics.push.start_push`.
    """

    time_s: float
    peak_force_n: float
    predicted_displacement_m: float
    requested_displacement_m: float
    force: np.ndarray = field(repr=False)
    direction: tuple[float, float] = (1.0, 0.0)
    mode: str = "pulse"
    offset: np.ndarray = field(default_factory=lambda: np.zeros(2), repr=False)
    predicted_offset: np.ndarray = field(default_factory=lambda: np.zeros(2), repr=False)
    heading_kick_rad: float = 0.0
    residual_speed_mps: float = 0.0
    drift_m: float = 0.0
    max_tilt_rad: float = 0.0
    peak_torque_nm: float = 0.0
    pure_translation: bool = False
    timestep_s: float = 0.0
    wrenches: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)), repr=False)
    cpu_time_s: float = 0.0
    guide: object = field(default=None, repr=False, compare=False)

    @property
    def pulse_steps(self) -> int:
        """Number of physics steps the pulse lasts (0 for a jump)."""
        return len(self.wrenches)

    @property
    def end_time_s(self) -> float:
        """The measurement point: when the pulse has ended (the jump's time for a jump) [s]."""
        return self.time_s + self.pulse_steps * self.timestep_s

    def wrench(self, i: int) -> np.ndarray:
        """World force and torque [N, N m], shape (6,), for physics step ``i`` of the pulse (0-based)."""
        if not 0 <= i < self.pulse_steps:
            raise IndexError(f"pulse step {i} outside [0, {self.pulse_steps})")
        return self.wrenches[i].copy()


def jump_report(disturbance: Disturbance, timestep_s: float = 0.0) -> PushReport:
    """The report of an exact jump by ``disturbance.offset`` (the kinematic backend, or ``mode="jump"``)."""
    d = disturbance
    return PushReport(
        time_s=d.time_s,
        peak_force_n=0.0,
        predicted_displacement_m=d.displacement_m,
        requested_displacement_m=d.displacement_m,
        force=np.zeros(3),
        direction=d.direction,
        mode="jump",
        offset=d.offset,
        predicted_offset=d.offset,
        timestep_s=timestep_s,
    )


_KEYWORDS = {"jump": {"mode": "jump"}, "pulse": {"mode": "pulse"}, "pure": {"pure_translation": True}}


def _parse_string(spec: str) -> Disturbance | None:
    text = spec.strip().lower()
    if text in ("none", "off", "0", ""):
        return None
    tokens = [t.strip() for t in text.split(",")]
    words = [t for t in tokens if t in _KEYWORDS]
    try:
        parts = [float(t) for t in tokens if t not in _KEYWORDS]
    except ValueError:
        raise ConfigError(
            f"Cannot read disturbance {spec!r}. Valid: 'none', metres in X at 10 s (e.g. '0.2'), "
            "or 'magnitude,time' or 'magnitude,time,dx,dy' (e.g. '0.2,10,1,0'), optionally followed by "
            "',jump' (the paper's pose jump) or ',pure' (a pulse that does not turn the chassis)."
        ) from None
    if len(parts) not in (1, 2, 4):
        raise ConfigError(
            f"Disturbance {spec!r} has {len(parts)} numbers; give 1 (metres), 2 (metres,time) or 4 (metres,time,dx,dy)."
        )
    if len(parts) == 1 and parts[0] == 0.0 and not words:
        return None
    kwargs = {"displacement_m": parts[0]}
    if len(parts) >= 2:
        kwargs["time_s"] = parts[1]
    if len(parts) == 4:
        kwargs["direction"] = (parts[2], parts[3])
    for w in words:
        kwargs.update(_KEYWORDS[w])
    return Disturbance(**kwargs)


def parse_disturbance(spec) -> Disturbance | None:
    """Turn a user value into a :class:`Disturbance` (or None for no push).

    Accepts None / "none" / 0, a number of metres (X at 10 s), a dict of
    :class:`Disturbance` fields, a string ``"magnitude[,time[,dx,dy]][,jump|,pure]"``,
    or a :class:`Disturbance`.
    """
    if spec is None or isinstance(spec, Disturbance):
        return spec
    if isinstance(spec, str):
        return _parse_string(spec)
    if isinstance(spec, dict):
        try:
            return Disturbance(**spec)
        except TypeError:
            valid = ", ".join(f.name for f in fields(Disturbance))
            raise ConfigError(f"Bad disturbance fields {sorted(spec)}; valid fields: {valid}.") from None
    if isinstance(spec, (int, float)) and not isinstance(spec, bool):
        return None if spec == 0 else Disturbance(displacement_m=float(spec))
    raise ConfigError(
        f"Cannot use {spec!r} as a disturbance. Valid: None, metres (float), a dict of Disturbance fields, "
        "a string 'magnitude[,time[,dx,dy]][,jump|,pure]', or a Disturbance."
    )
