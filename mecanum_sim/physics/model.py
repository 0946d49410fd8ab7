"""Loading the Mecanum MJCF and its variants, and the kinematics derived from the compiled model.

The MJCF in ``models/`` is the one source of truth for the chassis: wheel positions, axles, the roller axis at the
contact and the effective rolling radius of the roller hull are read off the ``MjModel``, never typed in again.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

from mecanum_sim.errors import ModelError
from mecanum_sim.physics.kinematics import ChassisKinematics
from mecanum_sim.registry import VARIANTS as _VARIANTS

#: Scene files shipped in ``models/``, by variant name.
VARIANTS = _VARIANTS
if "default" not in VARIANTS:
    VARIANTS.register("default", "scene.xml", "the chassis on a rubber-on-concrete floor (friction 1.0)")
    VARIANTS.register("low_friction", "scene_low_friction.xml", "the same on a low-friction floor (0.3)")
    VARIANTS.register(
        "fast",
        "scene_fast.xml",
        "8 rollers per wheel, 4 ms step (control periods must be multiples of 4 ms): 2.4x cheaper, for sweeps, "
        "training and throughput; its closed-loop tracking differs from the default's (models/README.md)",
    )

#: Floor sliding-friction coefficients the chassis model is valid for [-] (above, the soft contacts let it sink;
#: models/README.md, benchmarks/floor_friction.py).
FLOOR_FRICTION_RANGE: tuple[float, float] = (0.01, 2.0)
#: Wheel names of the shipped chassis in the paper's order, alpha = 45, 135, -135, -45 deg.
WHEEL_NAMES: tuple[str, ...] = ("wheel_fl", "wheel_rl", "wheel_rr", "wheel_fr")


def model_dir() -> Path:
    """Folder of the MJCF and the trained ANFIS files: ``<repo>/models``, or the installed ``mecanum_sim.models``."""
    source = Path(__file__).resolve().parents[2] / "models"
    if (source / VARIANTS["default"]).is_file():
        return source
    return Path(str(resources.files("mecanum_sim.models")))


def anfis_file(path_name: str, folder: str | Path | None = None) -> Path:
    """Where the trained ANFIS of a paper path lives: ``anfis_<path>.json`` in ``folder`` (default ``models/``)."""
    return Path(folder if folder is not None else model_dir()) / f"anfis_{path_name}.json"


def _resolve(variant: str | None, xml_path: str | Path | None) -> Path:
    if xml_path is not None:
        path = Path(xml_path)
        if not path.is_file():
            raise ModelError(f"Model file '{path}' does not exist.")
        return path
    name = "default" if variant is None else variant
    if name not in VARIANTS:
        raise ModelError(f"Unknown model variant '{name}'. Available: {', '.join(VARIANTS)}.")
    path = model_dir() / VARIANTS.get(name)
    if not path.is_file():
        raise ModelError(f"Model file '{path}' for variant '{name}' is missing from the installation.")
    return path


def _spec(variant: str | None, xml_path: str | Path | None) -> mujoco.MjSpec:
    path = _resolve(variant, xml_path)
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # MuJoCo raises ValueError with its parser message
        raise ModelError(f"Model file '{path}' could not be parsed: {exc}") from None


def _compile(spec: mujoco.MjSpec, origin: str) -> mujoco.MjModel:
    try:
        model = spec.compile()
    except Exception as exc:
        raise ModelError(f"Model '{origin}' could not be compiled: {exc}") from None
    ChassisIndex(model)  # fails early, naming what is missing, if this is not a chassis scene
    return model


def load_model(
    variant: str | None = "default",
    *,
    xml_path: str | Path | None = None,
    floor_friction: float | None = None,
    timestep: float | None = None,
) -> mujoco.MjModel:
    """Compile a chassis scene.

    Args:
        variant: One of :data:`VARIANTS` (ignored when ``xml_path`` is given).
        xml_path: A scene file of your own that includes the chassis.
        floor_friction: Override of the floor's sliding friction coefficient [-].
        timestep: Override of the physics timestep [s].

    Raises:
        ModelError: The file is missing or malformed, the variant is unknown,
            or an override is out of range.
    """
    spec = _spec(variant, xml_path)
    origin = str(xml_path) if xml_path is not None else str(variant)
    if floor_friction is not None:
        low, high = FLOOR_FRICTION_RANGE
        try:
            value = float(floor_friction) if not isinstance(floor_friction, (bool, str)) else float("nan")
        except (TypeError, ValueError):
            value = float("nan")
        if not (low <= value <= high):
            raise ModelError(
                f"floor_friction must be a sliding friction coefficient in [{low}, {high}], got {floor_friction!r} "
                "(above it the soft contacts let the chassis sink into the floor; see models/README.md)."
            )
        try:
            floor = spec.geom("floor")
        except Exception:
            floor = None
        if floor is None:
            raise ModelError(f"Model '{origin}' has no geom named 'floor' to set the friction of.")
        floor.friction = [value, floor.friction[1], floor.friction[2]]
    if timestep is not None:
        if not np.isfinite(timestep) or not 0.0 < timestep <= 0.01:
            raise ModelError(f"timestep must be in (0, 0.01] s, got {timestep!r}.")
        spec.option.timestep = float(timestep)
    return _compile(spec, origin)


class ChassisIndex:
    """Addresses of the chassis' free joint, wheel joints and actuators in a model.

    The chassis is the body and free joint named ``chassis``; every actuator driving a hinge of a body attached to
    it is a wheel, in actuator order (no wheel count or names assumed).
    """

    def __init__(self, model: mujoco.MjModel):
        def need(kind: mujoco.mjtObj, name: str) -> int:
            idx = mujoco.mj_name2id(model, kind, name)
            if idx < 0:
                raise ModelError(f"The model has no {kind.name[6:].lower()} named '{name}'; a chassis scene needs it.")
            return idx

        self.body = need(mujoco.mjtObj.mjOBJ_BODY, "chassis")
        free = need(mujoco.mjtObj.mjOBJ_JOINT, "chassis")
        if model.jnt_type[free] != mujoco.mjtJoint.mjJNT_FREE:
            raise ModelError("The joint named 'chassis' must be a free joint.")
        self.qpos = int(model.jnt_qposadr[free])
        self.qvel = int(model.jnt_dofadr[free])
        actuators, joints = [], []
        for a in range(model.nu):
            j = int(model.actuator_trnid[a, 0])
            if (
                model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT
                or model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE
            ):
                continue
            if model.body_parentid[model.jnt_bodyid[j]] == self.body:
                actuators.append(a)
                joints.append(j)
        if len(actuators) < 3:
            raise ModelError(
                f"The model has {len(actuators)} wheel actuators (actuators on hinges of bodies attached to "
                "'chassis'); an omni-directional chassis needs at least 3."
            )
        self.actuators = np.array(actuators)
        self.wheel_joints = np.array(joints)
        self.wheel_qpos = model.jnt_qposadr[self.wheel_joints].copy()
        self.wheel_dofs = model.jnt_dofadr[self.wheel_joints].copy()
        self.wheel_names = tuple(model.actuator(a).name or model.joint(j).name for a, j in zip(actuators, joints))
        self.wheel_bodies = model.jnt_bodyid[self.wheel_joints].copy()
        self.ctrl_range = model.actuator_ctrlrange[self.actuators].copy()
        limited = model.actuator_ctrllimited[self.actuators].astype(bool)
        if not np.all(limited):
            names = [n for n, lim in zip(self.wheel_names, limited) if not lim]
            raise ModelError(f"Wheel actuators {names} have no ctrlrange; the wheel-speed limits come from it.")

    @property
    def n_wheels(self) -> int:
        """Number of driven wheels."""
        return len(self.actuators)


@dataclass(frozen=True)
class ModelGeometry:
    """Wheel geometry read off a compiled model, in the chassis frame at ``qpos0``.

    Attributes:
        positions: Wheel centres relative to P, shape (n_wheels, 2) [m].
        axles: Unit axle (hinge) directions, shape (n_wheels, 3).
        rolling_directions: Unit ground direction a positive wheel speed rolls towards, (n_wheels, 2).
        roller_axes: Unit roller-axis direction at the contact (the driven direction), (n_wheels, 2).
        rolling_radius: Effective rolling radius of each wheel's hull, (n_wheels,) [m].
        hull_ripple: Peak-to-peak variation of the hull's lowest point over a turn, (n_wheels,) [m].
    """

    positions: np.ndarray
    axles: np.ndarray
    rolling_directions: np.ndarray
    roller_axes: np.ndarray
    rolling_radius: np.ndarray
    hull_ripple: np.ndarray


def _hull_profile(centres: np.ndarray, radii: np.ndarray, axle: np.ndarray, samples: int = 3600) -> np.ndarray:
    """Distance from the axle to the lowest point of the spheres (centres relative to the wheel) over one turn."""
    e1 = np.cross(axle, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axle, e1)  # with e1: an orthonormal basis of the wheel plane
    radial = np.hypot(centres @ e1, centres @ e2)
    angle = np.arctan2(centres @ e2, centres @ e1)
    # How far each sphere reaches along one fixed in-plane direction with the wheel turned by theta.
    theta = np.linspace(0.0, 2.0 * np.pi, samples, endpoint=False)
    reach = radial[None, :] * np.cos(angle[None, :] + theta[:, None]) + radii[None, :]
    return reach.max(axis=1)


def kinematics_from_model(model: mujoco.MjModel) -> tuple[ChassisKinematics, ModelGeometry]:
    """Derive the paper's J1, J2 (Eqs. 6-7) from a compiled chassis model.

    For wheel i with centre p_i, driven (roller-axis) direction a_i at the contact, rolling direction f_i and
    effective radius r_i, no slip along the roller axis gives ``a_i . (v + omega z x p_i) = r_i (f_i . a_i) u_i``:
    J1 row ``[a_x, a_y, a . (z x p_i)]`` and ``J2_ii = r_i cos(gamma_i)``, ``cos(gamma_i) = f_i . a_i``.
    """
    index = ChassisIndex(model)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    frame = (data.xmat[index.body].reshape(3, 3), data.xpos[index.body])
    wheels = [_wheel_geometry(model, data, frame, int(joint)) for joint in index.wheel_joints]
    geometry = ModelGeometry(*(np.array(v) for v in zip(*wheels)))
    a, p = geometry.roller_axes, geometry.positions
    J1 = np.column_stack([a[:, 0], a[:, 1], a[:, 1] * p[:, 0] - a[:, 0] * p[:, 1]])
    J2 = geometry.rolling_radius * np.sum(geometry.rolling_directions * a, axis=1)
    return ChassisKinematics(J1=J1, J2=J2), geometry


def _wheel_geometry(model: mujoco.MjModel, data: mujoco.MjData, frame: tuple, joint: int) -> tuple:
    """The :class:`ModelGeometry` fields of one wheel, in the chassis frame ``(R, p)``."""
    chassis_R, chassis_p = frame
    wheel = int(model.jnt_bodyid[joint])
    centre_world = data.xpos[wheel]
    axle = chassis_R.T @ data.xaxis[joint]
    roll = np.cross(axle, [0.0, 0.0, 1.0])
    rollers = [b for b in range(model.nbody) if model.body_parentid[b] == wheel]
    if not rollers:
        raise ModelError(f"Wheel body '{model.body(wheel).name}' has no roller bodies.")
    centres, sphere_r, axes = [], [], []
    for body in rollers:
        for g in range(model.body_geomadr[body], model.body_geomadr[body] + model.body_geomnum[body]):
            if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0:
                continue  # visual geom
            if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_SPHERE:
                raise ModelError(
                    f"Roller geom '{model.geom(g).name}' is a {mujoco.mjtGeom(model.geom_type[g]).name}; "
                    "the kinematics derivation supports sphere-chain rollers only."
                )
            centres.append(chassis_R.T @ (data.geom_xpos[g] - centre_world))
            sphere_r.append(model.geom_size[g, 0])
        hinge = model.body_jntadr[body]
        if model.body_jntnum[body] != 1 or model.jnt_type[hinge] != mujoco.mjtJoint.mjJNT_HINGE:
            raise ModelError(f"Roller body '{model.body(body).name}' must have exactly one hinge joint.")
        # Roller axis turned about the axle back to the bottom of the wheel.
        rel = chassis_R.T @ (data.xpos[body] - centre_world)
        rel_plane = rel - axle * (rel @ axle)
        to_bottom = _rotation_between(rel_plane / np.linalg.norm(rel_plane), np.array([0.0, 0.0, -1.0]), axle)
        axes.append(to_bottom @ (chassis_R.T @ data.xaxis[hinge]))
    axes = np.array(axes)
    axes *= np.sign(axes @ axes[0])[:, None]
    if np.max(np.linalg.norm(axes - axes[0], axis=1)) > 1e-6:
        raise ModelError(f"The rollers of '{model.body(wheel).name}' are not all at the same angle.")
    a = axes.mean(axis=0)[:2]
    profile = _hull_profile(np.array(centres), np.array(sphere_r), axle)
    position = (chassis_R.T @ (centre_world - chassis_p))[:2]
    rolling = roll[:2] / np.linalg.norm(roll[:2])
    return position, axle, rolling, a / np.linalg.norm(a), profile.mean(), profile.max() - profile.min()


def _rotation_between(v_from: np.ndarray, v_to: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Rotation about unit ``axis`` taking unit ``v_from`` to ``v_to`` (both normal to it)."""
    angle = np.arctan2(axis @ np.cross(v_from, v_to), v_from @ v_to)
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)
