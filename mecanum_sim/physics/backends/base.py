"""The physics backend protocol: what the task (``MecanumTrackEnv``) needs of a simulator.

A backend owns the physics of one chassis. The env hands it a held wheel
command for one control period and the events that fall inside it (the push);
the backend advances its physics by the period's sub-steps, applies the
events where they fall, feeds an optional :class:`~mecanum_sim.physics.frames.FrameSampler`
on a global grid of physics steps, and reports the planar state the task reads.
Backends never see a controller, a reference or a reward.

Optional, for sensing: ``set_sensor_stream(True)`` makes every step's
:class:`StepOutcome` carry the period's :class:`~mecanum_sim.physics.samples.RawStream`
(one sample per physics step), and ``set_actuation_delay(steps)`` delays the
command by that many physics steps (:class:`CommandDelay`).

Implementations: :class:`~mecanum_sim.physics.backends.mujoco_backend.MuJoCoBackend` (contact
physics, roller slip) and :class:`~mecanum_sim.physics.backends.kinematic.KinematicBackend`
(the paper's Eq. 8 integrated exactly). A new one is a module plus a
``BACKENDS.register(...)`` line (see docs/ARCHITECTURE.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import mujoco
import numpy as np

from mecanum_sim.errors import ConfigError
from mecanum_sim.physics.backends.faults import Fault
from mecanum_sim.physics.disturbance import Disturbance, PushReport
from mecanum_sim.physics.frames import FrameSampler
from mecanum_sim.physics.robot import RobotSpec
from mecanum_sim.physics.samples import RawStream

__all__ = [
    "CommandDelay",
    "PhysicsBackend",
    "PhysicsParameters",
    "PlanarState",
    "PushEvent",
    "StepOutcome",
    "substeps_per_period",
]


@dataclass(frozen=True)
class PlanarState:
    """What the task reads after a control period.

    Attributes:
        pose: ``[x, y, phi]`` of P [m, m, rad]; phi continuous (never wrapped).
        wheel_speeds: Mean wheel speeds over the period [rad/s], (n_wheels,).
        wheel_angles: Wheel hinge angles [rad], (n_wheels,).
        twist: Mean body twist over the period [m/s, m/s, rad/s].
        slip: Twist the wheel speeds imply (no-slip kinematics) minus ``twist``.
    """

    pose: np.ndarray
    wheel_speeds: np.ndarray
    wheel_angles: np.ndarray
    twist: np.ndarray
    slip: np.ndarray

    @classmethod
    def at_rest(cls, pose: np.ndarray, n_wheels: int) -> PlanarState:
        z = np.zeros(n_wheels)
        return cls(np.array(pose, dtype=float), z, z.copy(), np.zeros(3), np.zeros(3))


@dataclass(frozen=True)
class PhysicsParameters:
    """Physical parameters a scenario may vary per episode.

    Attributes:
        floor_friction: Floor sliding friction [-], or None for the model's.
        payload_kg: Mass added to the chassis [kg].
        com_offset_m: Offset (x, y) of the payload's centre of mass from the chassis' [m].
    """

    floor_friction: float | None = None
    payload_kg: float = 0.0
    com_offset_m: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class PushEvent:
    """A disturbance that starts at physics step ``step`` (counted from the episode start)."""

    step: int
    disturbance: Disturbance


@dataclass(frozen=True)
class StepOutcome:
    """What happened during one control period.

    Attributes:
        push: The realised push if one started in this period, else None.
        fault: A physics fault (the state is then not trustworthy), else None.
        samples: The period's physics-rate samples when the sensor stream is on, else None.
    """

    push: PushReport | None = None
    fault: Fault | None = None
    samples: RawStream | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def substeps_per_period(control_period_s: float, timestep_s: float) -> int:
    """Physics steps per control period.

    Raises:
        ConfigError: the period is not a positive multiple of the timestep.
    """
    n_sub = int(round(control_period_s / timestep_s))
    if n_sub < 1 or abs(n_sub * timestep_s - control_period_s) > 1e-9:
        raise ConfigError(
            f"control_period {control_period_s!r} s must be a positive multiple of the physics timestep {timestep_s} s."
        )
    return n_sub


class CommandDelay:
    """Wheel commands that reach the wheels ``steps`` physics steps after the controller gives them.

    Commands change at period starts (global physics step p n_sub); before the first one arrives the
    wheels get zero. The history is an immutable tuple, so it can be part of a backend snapshot.

    Args:
        n_sub: Physics steps per control period.
        steps: Delay [physics steps], >= 0.
        n_wheels: Number of wheels.
    """

    def __init__(self, n_sub: int, steps: int, n_wheels: int) -> None:
        if steps < 0:
            raise ConfigError(f"actuation delay must be >= 0 physics steps, got {steps}")
        self.n_sub, self.steps, self.n_wheels = int(n_sub), int(steps), int(n_wheels)
        self.reset()

    def reset(self) -> None:
        """Forget every command (a new episode)."""
        self.history: tuple[tuple[int, np.ndarray], ...] = ((0, np.zeros(self.n_wheels)),)

    def segments(self, period: int, command: np.ndarray) -> list[tuple[int, int, np.ndarray]]:
        """Give ``command`` at the start of ``period``; the (start, stop, command) runs of the period's steps."""
        base = period * self.n_sub
        arrivals = [h for h in self.history if h[0] <= base][-1:] + [h for h in self.history if h[0] > base]
        arrivals.append((base + self.steps, np.asarray(command, dtype=float)))
        self.history = tuple(arrivals)
        runs = []
        for (start, cmd), nxt in zip(arrivals, arrivals[1:] + [(base + self.n_sub, None)]):
            lo, hi = max(start, base) - base, min(nxt[0], base + self.n_sub) - base
            if hi > lo:
                runs.append((lo, hi, cmd))
        return runs


@runtime_checkable
class PhysicsBackend(Protocol):
    """The interface every physics backend implements.

    Attributes:
        name: Registry name (``"mujoco"``, ``"kinematic"``, ...).
        model, data: The MuJoCo model and data (the kinematic backend places
            the bodies in them for frames and rendering).
        robot: The chassis as read from ``model``.
        n_sub: Physics steps per control period.
        state: The planar state after the latest period.
    """

    name: str
    model: mujoco.MjModel
    data: mujoco.MjData
    robot: RobotSpec
    n_sub: int
    state: PlanarState

    def reset(self, pose: np.ndarray) -> None:
        """Put the chassis at rest at ``pose`` [m, m, rad]; physics step counter to 0."""

    def configure(self, physics: PhysicsParameters) -> None:
        """Apply an episode's physical parameters before :meth:`reset` (a no-op where the backend lacks them)."""

    def step(
        self, command: np.ndarray, events: tuple[PushEvent, ...] = (), observer: FrameSampler | None = None
    ) -> StepOutcome:
        """Hold ``command`` [rad/s] for one control period, applying ``events`` where they fall."""

    def body_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions (nbody, 3) and quaternions (nbody, 4) of every body for the current state."""

    def get_state(self) -> Any:
        """An opaque snapshot that :meth:`set_state` restores bit-identically."""

    def set_state(self, state: Any) -> None:
        """Restore a :meth:`get_state` snapshot of this backend (raises ``ConfigError`` if foreign)."""
