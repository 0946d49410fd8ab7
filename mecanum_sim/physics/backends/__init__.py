"""Physics backends behind one protocol, registered by name in :data:`mecanum_sim.registry.BACKENDS`."""

from mecanum_sim.physics.backends.base import (
    PhysicsBackend,
    PhysicsParameters,
    PlanarState,
    PushEvent,
    StepOutcome,
    substeps_per_period,
)
from mecanum_sim.physics.backends.kinematic import KinematicBackend
from mecanum_sim.physics.backends.mujoco_backend import MuJoCoBackend
from mecanum_sim.registry import BACKENDS

if "mujoco" not in BACKENDS:
    BACKENDS.register(
        "mujoco", MuJoCoBackend, "MuJoCo contact physics: passive rollers, roller slip, the push as a force"
    )
    BACKENDS.register("kinematic", KinematicBackend, "the paper's ideal model: Eq. 8 integrated exactly, no slip")

__all__ = [
    "BACKENDS",
    "KinematicBackend",
    "MuJoCoBackend",
    "PhysicsBackend",
    "PhysicsParameters",
    "PlanarState",
    "PushEvent",
    "StepOutcome",
    "substeps_per_period",
]
