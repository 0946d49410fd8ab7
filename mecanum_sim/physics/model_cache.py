"""A per-process cache of compiled chassis models and their kinematics, keyed by (variant, floor friction, file,
timestep) and the model files' modification times; callers get private copies, so an entry never changes."""

from __future__ import annotations

import copy
import functools
from pathlib import Path
from typing import NamedTuple

import mujoco

from mecanum_sim.physics.kinematics import ChassisKinematics
from mecanum_sim.physics.model import ModelGeometry, kinematics_from_model, load_model, model_dir


class Chassis(NamedTuple):
    """A compiled chassis scene, its J1, J2 (Eqs. 6-7) and wheel geometry (private copies)."""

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
    """``load_model`` (same arguments and errors, which are not cached) plus ``kinematics_from_model``, once."""
    key_path = None if xml_path is None else str(Path(xml_path).resolve())
    key_variant = None if xml_path is not None else variant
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
    """Forget every cached model."""
    _compiled.cache_clear()


def cache_info() -> functools._CacheInfo:
    """Hits, misses and size of this process's cache."""
    return _compiled.cache_info()
