"""Rendering of the chassis and its reference path: RGB and metric depth headless, or a live viewer.

:class:`ChassisRenderer` draws an ``MjData`` of a chassis scene from a camera
that follows the chassis reference point P in the plane, with the reference
path as a polyline on the floor and the current reference pose as
a translucent footprint with a heading arrow. Modes: ``"rgb_array"`` (H, W, 3)
uint8, ``"depth_array"`` (H, W) float32 [m] (scene geometry only, no
overlays: the path is not a physical object a depth camera would see), and
``"human"`` (MuJoCo's passive viewer, only where a display exists).

Offscreen modes open an OpenGL context through
:mod:`mecanum_sim.io.gl_backend` (``MUJOCO_GL`` if set, else EGL, then OSMesa).

Example (the kinematic backend has no physics: place the chassis, then
``mj_kinematics`` makes the body poses current)::

    model = load_model(); data = mujoco.MjData(model); index = ChassisIndex(model)
    path = get_path("circle"); poses = path.sample(np.linspace(0.0, 30.0, 301))
    with ChassisRenderer(model, width=480, height=480, reference_path=poses) as renderer:
        data.qpos[index.qpos : index.qpos + 2] = [0.5, 0.2]
        mujoco.mj_kinematics(model, data)
        frame = renderer.render(data, reference_pose=path.pose(0.0))  # (480, 480, 3) uint8

Gymnasium (for ``env.render()``): ``metadata["render_modes"] = list(RENDER_MODES)``,
``metadata["render_fps"] = 1 / control_period`` per instance (one frame per
step), ``render_mode``, ``width`` and ``height`` keyword arguments; make the
renderer lazily on the first ``render()`` (``check_env`` renders before any
reset), close it in ``env.close()``; on the mujoco backend call
``mj_kinematics`` first (after ``mj_step`` the body poses lag ``qpos`` by one
step; it does not change the next step). In ``"human"`` mode call ``render()``
at the end of ``step()`` and ``reset()``, as Gymnasium's envs do.
"""

from __future__ import annotations

import threading
import weakref
from typing import Any

import mujoco
import numpy as np

from mecanum_sim.errors import ConfigError
from mecanum_sim.io.gl_backend import RenderError, failure_message, has_display, open_gl_context, select_gl_backend
from mecanum_sim.io.render_overlay import MAX_TRAIL_SEGMENTS, Overlay, add_overlay, footprint, path_segments
from mecanum_sim.physics.model import ChassisIndex

__all__ = ["RENDER_MODES", "RenderError", "ChassisRenderer"]

RENDER_MODES: tuple[str, ...] = ("rgb_array", "depth_array", "human")
_MAX_SIZE_PX = 4096


def _free_gl(gl_context: Any, mjr_context: mujoco.MjrContext) -> None:
    gl_context.make_current()
    mjr_context.free()
    gl_context.free()


def _close_viewer(viewer: Any, threads: list[threading.Thread]) -> None:
    viewer.close()
    # The viewer draws on a daemon thread; exiting while it still runs crashes
    # the interpreter (a segfault after close() under Xvfb), so wait for it.
    for thread in threads:
        thread.join(timeout=5.0)


def _check_options(
    mode: str, distance: float, azimuth: float | None, elevation: float | None, max_segments: int
) -> None:
    if mode not in RENDER_MODES:
        raise ConfigError(f"Unknown render mode {mode!r}. Available: {', '.join(RENDER_MODES)}.")
    if not (np.isfinite(distance) and distance > 0.0):
        raise ConfigError(f"camera_distance must be a positive distance [m], got {distance!r}.")
    for name, angle in (("camera_azimuth", azimuth), ("camera_elevation", elevation)):
        if angle is not None and not np.isfinite(angle):
            raise ConfigError(f"{name} must be a finite angle [deg] or None, got {angle!r}.")
    if not isinstance(max_segments, (int, np.integer)) or max_segments < 1:
        raise ConfigError(f"max_path_segments must be an integer >= 1, got {max_segments!r}.")


def _check_size(name: str, value: int) -> int:
    if not isinstance(value, (int, np.integer)) or not 1 <= value <= _MAX_SIZE_PX:
        raise ConfigError(f"{name} must be an integer number of pixels in [1, {_MAX_SIZE_PX}], got {value!r}.")
    return int(value)


def _metric_depth(zbuffer: np.ndarray, model: mujoco.MjModel) -> np.ndarray:
    """Distance along the optical axis [m] from MuJoCo's reversed-Z depth buffer (mjDEPTH_ZEROFAR).

    With reversed Z the buffer holds 1 at the near plane n and 0 at the far
    plane f, and 1/depth is linear in it: 1/d = 1/f + z (1/n - 1/f), so
    d = n f / (n + z (f - n)). In float64: float32 loses millimetres far out.
    """
    near = model.vis.map.znear * model.stat.extent
    far = model.vis.map.zfar * model.stat.extent
    z = zbuffer.astype(np.float64)
    return (near * far / (near + z * (far - near))).astype(np.float32)


class ChassisRenderer:
    """Draws a chassis scene from a camera that follows the chassis, with the reference path.

    The camera is a free camera whose look-at point is set to P's planar
    position every frame at P's rest height, rather than mjCAMERA_TRACKING:
    tracking reads ``subtree_com``, which ``mj_kinematics`` (the kinematic
    backend's only update) leaves stale, and it would bob with the roller
    ripple in z. Azimuth and elevation stay fixed in the world, so the path
    keeps its orientation on screen.

    Args:
        model: A chassis scene (see :func:`~mecanum_sim.physics.model.load_model`). Its
            offscreen framebuffer (``vis.global_.offwidth/offheight``) is enlarged
            to ``width`` x ``height`` if smaller.
        mode: One of :data:`RENDER_MODES`.
        width: Image width [px].
        height: Image height [px].
        camera_distance: Camera distance from the look-at point [m].
        camera_azimuth: Camera azimuth [deg]; default the scene's ``<global azimuth>``.
        camera_elevation: Camera elevation [deg], negative looks down; default the scene's.
        reference_path: Reference poses ``[x, y(, phi)]`` [m, m, rad], shape (N, 2 or 3),
            drawn as a polyline; see :meth:`set_reference_path`.
        max_path_segments: The polyline is subsampled to at most this many line segments.
        shadows_and_reflection: Draw shadows and the floor's reflection (the scene's look);
            off by default: under software GL they cost several times the frame time
            (``benchmarks/bench_render.py``).

    Raises:
        ConfigError: An argument is out of range (the message says what is valid).
        RenderError: No OpenGL backend works (offscreen modes), or ``"human"`` without a display.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        mode: str = "rgb_array",
        width: int = 480,
        height: int = 480,
        camera_distance: float = 4.0,
        camera_azimuth: float | None = None,
        camera_elevation: float | None = None,
        reference_path: np.ndarray | None = None,
        max_path_segments: int = 400,
        shadows_and_reflection: bool = False,
    ):
        _check_options(mode, camera_distance, camera_azimuth, camera_elevation, max_path_segments)
        self._mode = mode
        self._width = _check_size("width", width)
        self._height = _check_size("height", height)
        self._line_width_px = max(2.0, self._height / 160.0)
        self._shadows_and_reflection = bool(shadows_and_reflection)
        self._model = model
        index = ChassisIndex(model)
        self._body = index.body
        self._lookat_height = float(model.qpos0[index.qpos + 2])
        self._footprint = footprint(model, index.body)
        self._max_path_segments = int(max_path_segments)
        self._segments = path_segments(reference_path, self._max_path_segments)
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._camera.distance = float(camera_distance)
        # The scene file's <visual><global azimuth elevation> is its author's chosen view.
        self._camera.azimuth = model.vis.global_.azimuth if camera_azimuth is None else camera_azimuth
        self._camera.elevation = model.vis.global_.elevation if camera_elevation is None else camera_elevation
        self._option = mujoco.MjvOption()
        self._viewer: Any = None
        self._viewer_data: mujoco.MjData | None = None
        self._finalizer: weakref.finalize | None = None
        self._closed = False
        if mode == "human":
            if not has_display():
                raise RenderError(
                    'render_mode "human" opens a window and needs a display (DISPLAY or WAYLAND_DISPLAY); '
                    'headless, use "rgb_array" or "depth_array".'
                )
            self.backend = "viewer"
        else:
            self._open_offscreen()

    def _open_offscreen(self) -> None:
        backend = select_gl_backend()
        model = self._model
        # MjrContext sizes its offscreen framebuffer from the model's visual settings.
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self._width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self._height)
        self._gl = open_gl_context(backend, self._width, self._height)
        try:
            self._mjr = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        except Exception as exc:
            self._gl.free()
            raise RenderError(failure_message({backend: f"MjrContext: {exc}"})) from None
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._mjr)
        self._mjr.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        # Freed at close() or garbage collection, and at interpreter exit before the GL modules are torn down.
        self._finalizer = weakref.finalize(self, _free_gl, self._gl, self._mjr)
        extra = self._max_path_segments + 2 * MAX_TRAIL_SEGMENTS + 8  # path, two trails, markers
        self._scene = mujoco.MjvScene(model, maxgeom=model.ngeom + extra)
        flags = self._scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self._shadows_and_reflection
        if self._mode == "depth_array":
            # Flat shading without lights, shadows, reflections or skybox: only geometry writes depth.
            flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        self._rect = mujoco.MjrRect(0, 0, self._width, self._height)
        self.backend = backend

    @property
    def mode(self) -> str:
        """The render mode, one of :data:`RENDER_MODES`."""
        return self._mode

    @property
    def width(self) -> int:
        """Image width [px]."""
        return self._width

    @property
    def height(self) -> int:
        """Image height [px]."""
        return self._height

    def set_reference_path(self, reference_path: np.ndarray | None) -> None:
        """Replace the drawn path: poses ``[x, y(, phi)]`` [m, m, rad], shape (N >= 2, 2 or 3), or None for none."""
        self._segments = path_segments(reference_path, self._max_path_segments)

    def render(
        self, data: mujoco.MjData, reference_pose: np.ndarray | None = None, overlay: Overlay | None = None
    ) -> np.ndarray | None:
        """Draw ``data`` as it is (call ``mj_kinematics`` first if ``qpos`` changed since the last update).

        Args:
            data: State of this renderer's model; only its body and geom poses are read.
            reference_pose: Current reference ``[x, y, phi]`` [m, m, rad], marked by a footprint
                and a heading arrow; None for no marker.
            overlay: Trails, an arrow and a line of text for this frame (``"rgb_array"`` only), or None.

        Returns:
            ``"rgb_array"``: (height, width, 3) uint8; ``"depth_array"``: (height, width) float32,
            distance along the optical axis [m] (``model.vis.map.zfar * stat.extent`` where
            nothing is hit); ``"human"``: None.

        Raises:
            RenderError: The renderer is closed.
            ConfigError: ``reference_pose`` is not 3 finite numbers, or (``"human"``) ``data`` is
                another MjData than the one the viewer shows.
        """
        if self._closed:
            raise RenderError("This renderer is closed; make a new one.")
        pose = None
        if reference_pose is not None:
            pose = np.asarray(reference_pose, dtype=float)
            if pose.shape != (3,) or not np.all(np.isfinite(pose)):
                raise ConfigError(
                    f"reference_pose must be 3 finite numbers [x m, y m, phi rad], got {reference_pose!r}."
                )
        if self._mode == "human":
            return self._render_viewer(data, pose)
        self._follow(self._camera, data)
        mujoco.mjv_updateScene(
            self._model, data, self._option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )
        self._gl.make_current()
        if self._mode == "depth_array":
            mujoco.mjr_render(self._rect, self._scene, self._mjr)
            zbuffer = np.empty((self._height, self._width), dtype=np.float32)
            mujoco.mjr_readPixels(None, zbuffer, self._rect, self._mjr)
            return _metric_depth(zbuffer[::-1], self._model)  # OpenGL rows run bottom-up
        add_overlay(self._scene, self._segments, self._line_width_px, pose, self._footprint, overlay)
        mujoco.mjr_render(self._rect, self._scene, self._mjr)
        if overlay is not None and overlay.text:
            grid = mujoco.mjtGridPos.mjGRID_TOPLEFT
            mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, grid, self._rect, overlay.text, "", self._mjr)
        rgb = np.empty((self._height, self._width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(rgb, None, self._rect, self._mjr)
        return np.ascontiguousarray(rgb[::-1])

    def _follow(self, camera: mujoco.MjvCamera, data: mujoco.MjData) -> None:
        camera.lookat[:] = [data.xpos[self._body, 0], data.xpos[self._body, 1], self._lookat_height]

    def _render_viewer(self, data: mujoco.MjData, pose: np.ndarray | None) -> None:
        if self._viewer is None:
            import mujoco.viewer

            before = set(threading.enumerate())
            try:
                self._viewer = mujoco.viewer.launch_passive(self._model, data, show_left_ui=False, show_right_ui=False)
            except Exception as exc:
                raise RenderError(f"The MuJoCo viewer could not start: {exc}") from None
            threads = [t for t in threading.enumerate() if t not in before]
            self._finalizer = weakref.finalize(self, _close_viewer, self._viewer, threads)
            self._viewer_data = data
            with self._viewer.lock():
                for name in ("type", "distance", "azimuth", "elevation"):
                    setattr(self._viewer.cam, name, getattr(self._camera, name))
        if data is not self._viewer_data:
            raise ConfigError("The viewer shows the MjData it was opened with; pass that same MjData to render().")
        if not self._viewer.is_running():  # the user closed the window
            return None
        with self._viewer.lock():
            self._follow(self._viewer.cam, data)
            self._viewer.user_scn.ngeom = 0
            add_overlay(self._viewer.user_scn, self._segments, self._line_width_px, pose, self._footprint)
        self._viewer.sync()
        return None

    def close(self) -> None:
        """Free the GL context (or close the viewer window). Safe to call more than once."""
        if self._finalizer is not None:
            self._finalizer()  # a finalizer runs at most once
        self._viewer = None
        self._closed = True

    def __enter__(self) -> ChassisRenderer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
