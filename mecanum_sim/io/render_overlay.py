"""What :class:`~mecanum_sim.io.render.ChassisRenderer` draws over the scene: the reference path and pose,
and per frame an :class:`Overlay` (trails such as the driven path and the estimate, an arrow such as the
push, a line of text).

Lines are GL lines of a fixed width in pixels rather than capsules: a capsule is a tessellated mesh, and
software GL (llvmpipe, what EGL and OSMesa give on a machine without a GPU) pays for every triangle.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from mecanum_sim.errors import ConfigError

__all__ = ["MAX_TRAIL_SEGMENTS", "Overlay", "add_geom", "add_overlay", "footprint", "path_segments"]

#: Each trail is subsampled to at most this many line segments.
MAX_TRAIL_SEGMENTS = 200
_PATH_RGBA = (1.0, 0.55, 0.1, 1.0)
_REFERENCE_RGBA = (0.2, 0.9, 0.3, 0.45)
_ARROW_RGBA = (0.9, 0.1, 0.1, 1.0)
_OVERLAY_Z_M = 0.01  # just above the floor (z = 0) so the floor does not hide it


@dataclass(frozen=True)
class Overlay:
    """What one frame draws beyond the path and the reference pose.

    Attributes:
        trails: Polylines on the floor: ``((N, 2) points [m], rgba)`` pairs.
        arrow: Start and end points (3,) [m] of an arrow, or None.
        text: A line of text in the frame's top-left corner, or None.
    """

    trails: tuple[tuple[np.ndarray, tuple[float, float, float, float]], ...] = ()
    arrow: tuple[np.ndarray, np.ndarray] | None = None
    text: str | None = None


def _lines(scene: mujoco.MjvScene, segments: np.ndarray, rgba: tuple, width_px: float) -> None:
    for a, b in segments:
        geom = add_geom(scene, mujoco.mjtGeom.mjGEOM_LINE, rgba)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width_px, a, b)


def path_segments(poses: np.ndarray | None, max_segments: int, z: float = _OVERLAY_Z_M) -> np.ndarray:
    """Polyline segment end points at height ``z`` above the floor, shape (M, 2, 3) [m], at most ``max_segments``."""
    if poses is None:
        return np.zeros((0, 2, 3))
    arr = np.asarray(poses, dtype=float)
    if arr.ndim != 2 or arr.shape[0] < 2 or arr.shape[1] not in (2, 3) or not np.all(np.isfinite(arr)):
        raise ConfigError(
            "reference_path must be finite poses [x m, y m(, phi rad)] of shape (N >= 2, 2 or 3), "
            f"got shape {arr.shape}."
        )
    stride = int(np.ceil((len(arr) - 1) / max_segments))
    points = arr[::stride, :2]
    if (len(arr) - 1) % stride:
        points = np.vstack([points, arr[-1, :2]])  # always end where the path ends
    points = np.column_stack([points, np.full(len(points), z)])
    return np.stack([points[:-1], points[1:]], axis=1)


def add_geom(scene: mujoco.MjvScene, kind: mujoco.mjtGeom, rgba: tuple, size=None, pos=None, mat=None) -> Any:
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(
        geom,
        kind,
        np.zeros(3) if size is None else size,
        np.zeros(3) if pos is None else pos,
        np.eye(3).ravel() if mat is None else mat,
        np.asarray(rgba, dtype=np.float32),
    )
    geom.category = mujoco.mjtCatBit.mjCAT_DECOR
    scene.ngeom += 1
    return geom


def add_overlay(
    scene: mujoco.MjvScene,
    segments: np.ndarray,
    line_width_px: float,
    reference_pose: np.ndarray | None,
    footprint: np.ndarray,
    overlay: Overlay | None = None,
) -> None:
    """Append the path polyline, the reference-pose marker and ``overlay`` to a scene (after mjv_updateScene)."""
    _lines(scene, segments, _PATH_RGBA, line_width_px)
    for points, rgba in () if overlay is None else overlay.trails:
        if len(points) > 1:
            _lines(scene, path_segments(points, MAX_TRAIL_SEGMENTS, 1.5 * _OVERLAY_Z_M), rgba, line_width_px)
    if overlay is not None and overlay.arrow is not None:
        arrow = add_geom(scene, mujoco.mjtGeom.mjGEOM_ARROW, _ARROW_RGBA)
        mujoco.mjv_connector(arrow, mujoco.mjtGeom.mjGEOM_ARROW, 0.03, *overlay.arrow)
    if reference_pose is None:
        return
    x, y, phi = np.asarray(reference_pose, dtype=float)
    c, s = np.cos(phi), np.sin(phi)
    mat = np.array([c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0])
    add_geom(scene, mujoco.mjtGeom.mjGEOM_BOX, _REFERENCE_RGBA, [*footprint, 0.004], [x, y, _OVERLAY_Z_M], mat)
    tip = np.array([x + footprint[0] * c, y + footprint[0] * s, 2.0 * _OVERLAY_Z_M])
    arrow = add_geom(scene, mujoco.mjtGeom.mjGEOM_ARROW, _REFERENCE_RGBA[:3] + (1.0,))
    mujoco.mjv_connector(arrow, mujoco.mjtGeom.mjGEOM_ARROW, 0.03, [x, y, 2.0 * _OVERLAY_Z_M], tip)


def footprint(model: mujoco.MjModel, body: int) -> np.ndarray:
    """Half length and half width of the chassis' largest visual box [m] (drawn at the reference pose)."""
    boxes = [
        g
        for g in range(model.body_geomadr[body], model.body_geomadr[body] + model.body_geomnum[body])
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
        and model.geom_contype[g] == 0
        and model.geom_conaffinity[g] == 0
    ]
    if not boxes:
        return np.array([0.3, 0.15])
    return model.geom_size[max(boxes, key=lambda g: np.prod(model.geom_size[g, :2])), :2].copy()
