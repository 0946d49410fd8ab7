"""The compiled MuJoCo model as Rerun entities, and the default blueprint of a recording.

Used by :mod:`mecanum_sim.io.recording`, which owns the file; the two modules hold
every line of Rerun code in the project. Every MuJoCo body is one entity,
nested as the body tree (index 0, the world body, is ``world``:
``world/chassis/wheel_fl/roller_fl_0``); its geoms are logged once, static,
in the body's frame as ``<body>/visual/<shape>`` (geoms that do not collide)
and ``<body>/collision/<shape>``. Poses over time are sent relative to the
parent body, so the viewer composes the tree.
"""

from __future__ import annotations

import re
from collections import defaultdict

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

__all__ = [
    "ESTIMATE",
    "FIXES",
    "STEP_TIMELINE",
    "TIMELINE",
    "TRAJECTORY",
    "blueprint",
    "body_paths",
    "chassis_body",
    "log_floor",
    "log_geometry",
    "relative_poses",
    "step_of",
    "time_index",
    "xyzw",
]

#: The time timeline of every recording: simulated time [s].
TIMELINE = "sim_time"
#: The sequence timeline beside it: the control step k (sample k is at t = k T; a body frame
#: between two samples belongs to the step it leads up to, so step k shows the state at k T).
STEP_TIMELINE = "step"
#: Entity of the driven trajectory: one segment per frame, accumulated by the view (see :func:`blueprint`).
TRAJECTORY = "world/trajectory"
#: Entities of the estimated trajectory (one segment per control step) and of the fixes, accumulated alike.
ESTIMATE = "world/estimate"
FIXES = "world/fixes"

_FLOOR_MARGIN = 1.0  # floor extent beyond the paths when the model's plane is infinite [m]

_SHAPES = {
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_MESH): "mesh",
}


def _body_names(model: mujoco.MjModel) -> list[str]:
    names = []
    for b in range(model.nbody):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body_{b}"
        names.append(re.sub(r"[^A-Za-z0-9_\-]", "_", name))
    return names


def body_paths(model: mujoco.MjModel) -> list[str]:
    """Entity path of every body (index 0, the world body, is ``world``), nested as the body tree."""
    names = _body_names(model)
    paths = ["world"]
    for b in range(1, model.nbody):
        paths.append(f"{paths[model.body_parentid[b]]}/{names[b]}")
    return paths


def _is_collision(model: mujoco.MjModel, g: int) -> bool:
    return bool(model.geom_contype[g] or model.geom_conaffinity[g])


def _geom_groups(model: mujoco.MjModel) -> dict[tuple[int, str, str], list[int]]:
    """Geoms of the moving bodies by (body, "visual" | "collision", shape); world geoms (the floor) are left out."""
    groups: dict[tuple[int, str, str], list[int]] = defaultdict(list)
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        shape = _SHAPES.get(int(model.geom_type[g]))
        if b != 0 and shape is not None:
            groups[(b, "collision" if _is_collision(model, g) else "visual", shape)].append(g)
    return groups


def _collision_hidden(model: mujoco.MjModel) -> list[str]:
    """Collision entities of bodies that also have visual geoms: hidden by default in the 3D view."""
    paths = body_paths(model)
    kinds = defaultdict(set)
    for b, kind, _ in _geom_groups(model):
        kinds[b].add(kind)
    return [f"{paths[b]}/collision" for b in sorted(kinds) if kinds[b] == {"visual", "collision"}]


def xyzw(wxyz: np.ndarray) -> np.ndarray:
    return np.asarray(wxyz)[..., [1, 2, 3, 0]]


def _geom_color(model: mujoco.MjModel, g: int) -> np.ndarray:
    mat = model.geom_matid[g]
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
    return np.round(np.clip(rgba, 0.0, 1.0) * 255).astype(np.uint8)


def _geom_archetypes(model: mujoco.MjModel, geoms: list[int], shape: str) -> list:
    """The Rerun archetype(s) drawing ``geoms`` (all of one shape) in their body's frame."""
    pos = model.geom_pos[geoms]
    quat = xyzw(model.geom_quat[geoms])
    size = model.geom_size[geoms]
    colors = np.array([_geom_color(model, g) for g in geoms])
    labels = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom_{g}" for g in geoms]
    common = dict(colors=colors, labels=labels, show_labels=False)
    if shape == "box":
        return [rr.Boxes3D(half_sizes=size, centers=pos, quaternions=quat, fill_mode="solid", **common)]
    if shape in ("sphere", "ellipsoid"):
        half = np.repeat(size[:, :1], 3, axis=1) if shape == "sphere" else size
        return [rr.Ellipsoids3D(half_sizes=half, centers=pos, quaternions=quat, fill_mode="solid", **common)]
    if shape == "cylinder":
        return [
            rr.Cylinders3D(
                lengths=2 * size[:, 1], radii=size[:, 0], centers=pos, quaternions=quat, fill_mode="solid", **common
            )
        ]
    if shape == "capsule":
        # Rerun's capsule runs from its origin along +z; MuJoCo's is centred on the geom frame.
        axis = _quat_apply(model.geom_quat[geoms], np.array([0.0, 0.0, 1.0]))
        start = pos - axis * size[:, 1:2]
        return [rr.Capsules3D(lengths=2 * size[:, 1], radii=size[:, 0], translations=start, quaternions=quat, **common)]
    meshes = []
    for g, color in zip(geoms, colors):
        mesh = model.geom_dataid[g]
        v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
        verts = _quat_apply(model.geom_quat[g], model.mesh_vert[v0 : v0 + nv]) + model.geom_pos[g]
        meshes.append(
            rr.Mesh3D(vertex_positions=verts, triangle_indices=model.mesh_face[f0 : f0 + nf], albedo_factor=color)
        )
    return meshes


def log_geometry(rec: rr.RecordingStream, model: mujoco.MjModel) -> None:
    paths = body_paths(model)
    for (b, kind, shape), geoms in _geom_groups(model).items():
        archetypes = _geom_archetypes(model, geoms, shape)
        if shape == "mesh":
            for g, arch in zip(geoms, archetypes):
                rec.log(f"{paths[b]}/{kind}/mesh_{g}", arch, static=True)
        else:
            rec.log(f"{paths[b]}/{kind}/{shape}", archetypes[0], static=True)


def log_floor(rec: rr.RecordingStream, model: mujoco.MjModel, points: np.ndarray) -> None:
    """The world plane: the model's plane geom, cut to its size or to the paths plus a margin."""
    planes = [
        g for g in range(model.ngeom) if model.geom_bodyid[g] == 0 and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE
    ]
    g = planes[0] if planes else None
    lo = points[:, :2].min(axis=0) - _FLOOR_MARGIN
    hi = points[:, :2].max(axis=0) + _FLOOR_MARGIN
    z = 0.0
    color = np.array([51, 77, 102, 255], dtype=np.uint8)
    if g is not None:
        z = float(model.geom_pos[g][2])
        color = _geom_color(model, g)
        half = model.geom_size[g][:2]
        if np.all(half > 0):
            lo = model.geom_pos[g][:2] - half
            hi = model.geom_pos[g][:2] + half
    corners = np.array([[lo[0], lo[1], z], [hi[0], lo[1], z], [hi[0], hi[1], z], [lo[0], hi[1], z]])
    rec.log(
        "world/floor",
        rr.Mesh3D(
            vertex_positions=corners,
            triangle_indices=[[0, 1, 2], [0, 2, 3]],
            vertex_normals=np.tile([0.0, 0.0, 1.0], (4, 1)),
            albedo_factor=color,
        ),
        static=True,
    )


def relative_poses(
    model: mujoco.MjModel, xpos: np.ndarray, xquat: np.ndarray, bodies: int | slice = slice(None)
) -> tuple[np.ndarray, np.ndarray]:
    """Poses in the parent body's frame from world poses (F, nbody, 3 | 4): translations, quats (w, x, y, z).

    Args:
        model: The model the poses are of.
        xpos: World positions of every body [m], shape (F, nbody, 3).
        xquat: World orientations of every body (w, x, y, z), shape (F, nbody, 4).
        bodies: Which bodies: all (shapes (F, nbody, 3 | 4)) or one index (shapes (F, 3 | 4),
            without temporaries the size of all bodies' frames).
    """
    parent = model.body_parentid[bodies]
    qp_conj = xquat[:, parent] * np.array([1.0, -1.0, -1.0, -1.0])
    rel_t = _quat_apply(qp_conj, xpos[:, bodies] - xpos[:, parent])
    rel_q = _quat_mul(qp_conj, xquat[:, bodies])
    return rel_t, rel_q


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def _quat_apply(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) by unit quaternions ``q`` (..., 4) (w, x, y, z), broadcasting."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def step_of(ts: np.ndarray, period_s: float) -> np.ndarray:
    """Control step of each time: k for t in ((k - 1) T, k T] (1e-9 of a period tolerance), as int64."""
    return np.ceil(np.asarray(ts, dtype=float) / period_s - 1e-9).astype(np.int64)


def time_index(ts: np.ndarray, period_s: float) -> list:
    """The index columns of samples at times ``ts`` [s]: ``sim_time`` and the control ``step`` (period [s])."""
    ts = np.asarray(ts, dtype=float)
    return [rr.TimeColumn(TIMELINE, duration=ts), rr.TimeColumn(STEP_TIMELINE, sequence=step_of(ts, period_s))]


def chassis_body(model: mujoco.MjModel) -> int:
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "chassis")
    return b if b >= 0 else 1


def blueprint(model: mujoco.MjModel) -> rrb.Blueprint:
    """3D view beside the dl and dphi plots; q, wheels, slip, solver, sensing, events and metadata in tabs."""
    overrides = {path: rrb.EntityBehavior(visible=False) for path in _collision_hidden(model)}
    # The trajectory is logged as one short segment per frame (linear in the run's length); the
    # view shows every segment from the start up to the time cursor, so the path grows as it plays.
    up_to_cursor = [
        rrb.VisibleTimeRange(
            timeline, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.cursor_relative()
        )
        for timeline in (TIMELINE, STEP_TIMELINE)
    ]
    overrides.update({TRAJECTORY: up_to_cursor, ESTIMATE: up_to_cursor, FIXES: up_to_cursor})
    scene = rrb.Spatial3DView(name="Chassis", origin="world", overrides=overrides)
    errors = rrb.Vertical(
        rrb.TimeSeriesView(name="dl [cm]", origin="errors", contents=["$origin/dl", "$origin/dl_signed"]),
        rrb.TimeSeriesView(name="dphi [0.01 rad]", origin="errors/dphi"),
    )
    tabs = rrb.Tabs(
        rrb.TimeSeriesView(name="q", origin="mpc"),
        rrb.Vertical(
            rrb.TimeSeriesView(name="wheel commands [rad/s]", origin="wheels/command"),
            rrb.TimeSeriesView(name="wheel speeds [rad/s]", origin="wheels/measured"),
            name="wheels",
        ),
        rrb.Vertical(
            rrb.TimeSeriesView(name="slip vx, vy [m/s]", origin="slip", contents=["$origin/vx", "$origin/vy"]),
            rrb.TimeSeriesView(name="slip omega [rad/s]", origin="slip/omega"),
            name="slip",
        ),
        rrb.Vertical(
            rrb.TimeSeriesView(name="solve time [ms]", origin="solver/solve_time_ms"),
            rrb.TimeSeriesView(name="iterations", origin="solver/iterations"),
            rrb.TimeSeriesView(name="ok", origin="solver/ok"),
            name="solver",
        ),
        rrb.Vertical(
            rrb.TimeSeriesView(name="believed dl, dphi", origin="belief"),
            rrb.TimeSeriesView(name="estimate - truth", origin="estimate_error"),
            rrb.TimeSeriesView(name="gyro z [rad/s]", origin="sensors/gyro_z"),
            rrb.TimeSeriesView(name="accelerometer [m/s^2]", origin="sensors/accel"),
            rrb.TimeSeriesView(name="encoder rates [counts/s]", origin="sensors/encoder_rate"),
            name="sensing",
        ),
        rrb.TextLogView(name="events", contents=["events", "solver/status"]),
        rrb.TextDocumentView(name="metadata", origin="run/metadata"),
    )
    return rrb.Blueprint(
        rrb.Horizontal(scene, rrb.Vertical(errors, tabs, row_shares=[1, 1]), column_shares=[3, 2]),
        collapse_panels=True,
    )
