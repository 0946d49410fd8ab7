"""Physics backends behind one protocol, registered by name in :data:`mecanum_sim.registry.BACKENDS`."""

from mecanum_sim.backends.base import PhysicsBackend, PhysicsParameters, PlanarState, PushEvent, StepOutcome, substeps_per_period
from mecanum_sim.backends.kinematic import KinematicBackend
from mecanum_sim.backends.mujoco_backend import MuJoCoBackend
from mecanum_sim.backends.batched import BatchWorld
from mecanum_sim.registry import BACKENDS

if "mujoco" not in BACKENDS:
    BACKENDS.register("mujoco", MuJoCoBackend, "MuJoCo contact physics: passive rollers, roller slip, the push as a force")
    BACKENDS.register("kinematic", KinematicBackend, "the paper's ideal model: Eq. 8 integrated exactly, no slip")
    BACKENDS.register("mujoco-batched", BatchWorld, "the mujoco backend bit for bit, held periods run by mujoco.rollout; a world of BatchedMuJoCoBackend (mecanum_sim.batch)")

__all__ = ["BACKENDS", "KinematicBackend", "MuJoCoBackend", "PhysicsBackend", "PhysicsParameters", "PlanarState", "PushEvent", "StepOutcome", "substeps_per_period"]
