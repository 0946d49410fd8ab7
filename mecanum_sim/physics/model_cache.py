"""A per-process cache of compiled chassis models and the kinematics derived from them.

Compiling the MJCF and deriving the hull kinematics costs ~55 ms per env
(measured: ``load_model`` 34 ms, ``kinematics_from_model`` 20 ms), about 40 %
of a whole kinematic-backend rollout; copying a cached model costs 1.5 ms. A
sweep builds hundreds of envs from a handful of (variant, floor friction,
file, timestep) combinations, so each process compiles each combination once.
Callers get private copies (the ``MjModel`` and the kinematics' arrays can be
mutated), so a cached entry never changes. The cache lives in one process:
a model file edited while a sweep runs is not re-read by its workers.
"""

from __future__ import annotations

import copy
import functools
from pathlib import Path
from typing import NamedTuple

import mujoco

from mecanum_sim.physics.kinematics import ChassisKinematics
from mecanum_sim.physics.model import ModelGeometry, kinematics_from_model, load_model

__all__ = ["Chassis", "load_chassis", "cache_clear", "cache_info"]


class Chassis(NamedTuple):
    """A compiled chassis scene and what :func:`~mecanum_sim.physics.model.kinematics_from_model` derives from it.

    Attributes:
        model: The compiled scene (a private copy).
        kinematics: J1, J2 of the paper's Eqs. 6-7 (a private copy).
        geometry: Wheel geometry read off the model (a private copy).
    """

    model: mujoco.MjModel
    kinematics: ChassisKinematics
    geometry: ModelGeometry


def _folder_stamp(folder: Path) -> tuple:
    """Modification times of the MJCF files a scene may include, so an edited file is compiled again."""
    try:
        return tuple(sorted((f.name, f.stat().st_mtime_ns) for f in folder.glob("*.xml")))
    except OSError:
        return ()


@functools.lru_cache(maxsize=32)
def _compiled(
    variant: str | None, xml_path: str | None, floor_friction: float | None, timestep: float | None, stamp: tuple = ()
) -> Chassis:
    model = load_model(variant, xml_path=xml_path, floor_friction=floor_friction, timestep=timestep)
    kinematics, geometry = kinematics_from_model(model)
    return Chassis(model, kinematics, geometry)


def load_chassis(
    variant: str | None = "default",
    *,
    xml_path: str | Path | None = None,
    floor_friction: float | None = None,
    timestep: float | None = None,
) -> Chassis:
    """:func:`~mecanum_sim.physics.model.load_model` plus :func:`~mecanum_sim.physics.model.kinematics_from_model`, compiled once per process.

    Args:
        variant: One of :data:`mecanum_sim.physics.model.VARIANTS` (ignored when ``xml_path`` is given).
        xml_path: A scene file of your own that includes the chassis (keyed by its resolved path).
        floor_friction: Override of the floor's sliding friction coefficient [-].
        timestep: Override of the physics timestep [s].

    Raises:
        ModelError: As ``load_model`` (errors are not cached).
    """
    key_path = None if xml_path is None else str(Path(xml_path).resolve())
    key_variant = None if xml_path is not None else variant
    from mecanum_sim.physics.model import model_dir

    folder = Path(key_path).parent if key_path is not None else model_dir()
    cached = _compiled(
        key_variant,
        key_path,
        None if floor_friction is None else float(floor_friction),
        None if timestep is None else float(timestep),
        _folder_stamp(folder),
    )
    return Chassis(copy.copy(cached.model), copy.deepcopy(cached.kinematics), copy.deepcopy(cached.geometry))


def cache_clear() -> None:
    """Forget every cached model (benchmarks measure the uncached cost this way)."""
    _compiled.cache_clear()


def cache_info() -> functools._CacheInfo:
    """Hits, misses and size of this process's cache."""
    return _compiled.cache_info()
