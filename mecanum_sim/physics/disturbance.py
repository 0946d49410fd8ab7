"""The paper's push disturbance: what is asked for, and what was realised.

The paper (Sec. 4.2) displaces the robot by 0.2 m (Path I) or 0.1 m (Path II)
in world X at t = 10 s: an instantaneous jump of its ideal model.

**One meaning on both backends.** The requested displacement is the
displacement of P (the chassis origin) relative to the unpushed counterfactual
(the same run with the same wheel commands and no push), measured at the
*measurement point*: where the push has ended. For a pulse that is its end,
``time_s + pulse_s`` (:attr:`PushReport.end_time_s`), where the chassis is
released at rest relative to the counterfactual; for a jump, the jump itself.
The kinematic backend always jumps exactly by the offset at ``time_s`` (the
ideal model has no forces), with the same validity rules.

**Pulse (the default, MuJoCo).** A wrench on the chassis through
``xfrc_applied`` over ``pulse_s`` (0.3 s), acting at the robot's centre of mass
(the chassis body's, plus the moment that carries it to the whole robot's). It
is not a blind impulse: a blind impulse leaves the chassis sliding for a floor-
and direction-dependent time (more than 5 s on the low-friction floor along a
diagonal, where it glides on the two wheels whose rollers then roll freely), so
its displacement depends on when one looks (the former half-sine calibration
realised 0.98-1.94x the request 0.5 s after the push started). Instead a PID
(:class:`mecanum_sim.physics.push.Guide`) carries P relative to the counterfactual
along a minimum-jerk path of the requested length in the first 80 % of the
pulse, holds it for the last 20 %, and lets go: a hand that moves the robot by
the offset and releases it. (The plan re-aims the path by its miss if that
exceeds a quarter of ``tolerance``, which matters only at coarse timesteps.)
The push is planned on a scratch copy of the state with the commands held
(:func:`mecanum_sim.physics.push.plan_push`, which refuses what cannot be realised and
predicts the outcome) and then applied live against a shadow of the
counterfactual that takes the commands actually given at every physics step, so
a controller that changes them during the pulse still gets the request; with
the commands held the applied push is the plan, bit for bit. Cost: two scratch
simulations of ``pulse_s + settle_s`` (0.6 s simulated, ~30 ms CPU; the former
bisection took 25-80 ms) per push, plus one shadow step per pulse step.
``mode="jump"`` is the paper's own disturbance in MuJoCo too: the free joint's
x, y jump by the offset, velocities unchanged, then ``mj_forward`` (on a flat
floor every contact stays valid).

Accuracy (``python benchmarks/push_accuracy.py``, mujoco 4.1.0: 6 directions x
rest and driving starts, commands held): at the measurement point the realised
displacement is within 0.08 % of the request for 0.05-1.5 m on the default
floor and within 0.03 % on the low-friction floor; with feed-forward commands
that change every 0.1 s during the pulse, within 0.08 %
(``tests/test_env.py``). The paper's push under ANFIS-MPC (Path I, closed
loop): 0.2000 m at 10.3 s.

**Heading kick.** The pulse pushes only in the plane, yet the chassis turns, by
up to 0.08 rad for 0.2 m and 0.22 rad for 1 m on the default floor (0.02 and
0.04 rad on the low-friction floor); reported as
:attr:`PushReport.heading_kick_rad` and in the env's
``info["push_heading_kick_rad"]``. Why: the floor can hold the chassis only
through the four roller contacts, 0.17 m below the centre of mass the force
accelerates, so accelerating and catching the chassis pitches and rolls it and
shifts the normal load between the wheels (for 0.2 m along the body x, 129 N on
each front wheel against 71 N at the back, on average over the pulse; at 30 deg
off it, 40-152 N). Each contact passes force only along its roller axis, and in
this X arrangement every roller axis is tangential to the circle through the
wheels, so each wheel's force has the full lever arm l = 0.291 m about P. These
forces (the servos' resistance, the wheels' spin-up) cancel in yaw only if the
four contacts respond alike, and with unequal loads they do not. A push exactly
along the chassis' x or y axis from an exactly symmetric state is cancelled by
the chassis' mirror symmetry (kick 0), but that balance is fragile: with the
heading 1 mrad off the axis a 0.2 m push along x already turns the chassis by
30 mrad (contacts that momentarily unload make the response strongly
nonlinear). Measured (benchmark, 0.2 m from rest, 15-75 deg off the body x
axis): 27-62 mrad; with the chassis' mass centre moved down to the floor (no
load transfer) 1-12 mrad; cutting the wheels' spin inertia to 1 % changes it
(4-32 mrad) but does not remove it. ``pure_translation=True`` gives the paper's
pure translation: the same guide also applies a yaw torque
(``xfrc_applied[3:6]``) holding the counterfactual's heading; kick below 0.5
mrad up to 1 m (2 mrad at 1.5 m).

**After the measurement point** the chassis runs on with its commands. It is
released at rest relative to the counterfactual up to a few cm/s
(:attr:`PushReport.residual_speed_mps`), but a kicked chassis driven by the
same wheel speeds travels in a turned direction, so its offset from the
counterfactual keeps changing by about kick x distance travelled
(:attr:`PushReport.drift_m`, over ``settle_s`` with the commands held): up to
5.5 % of a 0.05 m push 0.2 s later while driving (1.4 % with pure translation).
The paper's push under ANFIS-MPC: 0.2000 m at 10.3 s, 0.2038 m at the
controller's next sample (10.5 s) with a -49 mrad kick; 0.2005 m there with
pure translation.

**Refused, never dropped** (:class:`~mecanum_sim.errors.ConfigError`, naming
the value and the valid range): fields out of range (:class:`Disturbance`); a
pulse that does not end by the episode's end, or a jump at or after it
(:func:`check_push_fits`); and, when the push starts, a pulse that needs more
than the force bound (30 x the robot's weight: at most ~F t^2 / (5.8 m) for a
path of t = 0.8 pulse_s), tilts the chassis past 10 deg, faults the physics or
misses the offset by more than ``tolerance``
(:func:`mecanum_sim.physics.push.plan_push`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from mecanum_sim.errors import ConfigError

__all__ = ["Disturbance", "PushReport", "MODES", "check_push_fits", "jump_report", "parse_disturbance"]

#: How a push is realised on the MuJoCo backend.
MODES = ("pulse", "jump")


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

        if not _real(self.displacement_m) or not 0.0 < self.displacement_m <= 2.0:
            raise bad("displacement_m", "in (0, 2] m")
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
