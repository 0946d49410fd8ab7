"""A video of a finished rollout: its sampled body frames drawn as ``env.render()`` draws a state, written as MP4.

The env samples every body's world pose at its ``frame_rate`` while it steps
(``result.frames``: ``xpos``, ``xquat``), so the motion between control
samples is there after the run. Each video frame takes the sampled frame
nearest to its time, places the bodies and their geoms in an ``MjData``
(:func:`place_bodies`: what ``mj_kinematics`` and ``mj_camlight`` would give
for those body poses, without needing ``qpos``), and draws it with
:class:`~mecanum_sim.io.render.ChassisRenderer`: the camera follows the chassis,
the reference path and the current reference pose are drawn, exactly as
``env.render()`` does. :func:`write_result_video` adds the driven trail, the
estimate the robot acted on (when it estimated its pose), the push as an arrow
for a second and the time and dl in the corner, and offers a top-down camera.
:func:`~mecanum_sim.io.video.write_video` streams the frames to the file (the
optional ``video`` extra).

Example::

    env = make_env(spec); result = run_episode(env, make_controller(spec, env))  # spec.frame_rate set
    write_result_video("run.mp4", env, result, fps=10.0, top_down=True)
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator

import mujoco
import numpy as np

from mecanum_sim.errors import RecordingError
from mecanum_sim.io.render_overlay import Overlay
from mecanum_sim.io.video import write_video
from mecanum_sim.physics.frames import Frames

__all__ = ["place_bodies", "result_overlays", "video_frame_indices", "write_result_video", "write_rollout_video"]

_TRAIL_RGBA = (0.95, 0.95, 0.95, 1.0)
_ESTIMATE_RGBA = (0.0, 0.67, 0.47, 1.0)
_ARROW_SHOWN_S = 1.0  # how long the push arrow stays in the video [s]
_ARROW_Z = 0.3  # the push arrow is drawn at this height, pointing at the chassis [m]
_TOP_DOWN = {"camera_elevation": -89.9, "camera_azimuth": 90.0, "camera_distance": 5.0}


def video_frame_indices(times: np.ndarray, fps: float) -> np.ndarray:
    """Indices of the samples nearest to t = 0, 1/fps, 2/fps, ... up to the last sample's time.

    Args:
        times: Sample times [s], increasing, shape (F,).
        fps: Video frame rate [Hz].

    Returns:
        One index per video frame (repeated where the samples are sparser than the video).
    """
    times = np.asarray(times, dtype=float)
    grid = times[0] + np.arange(int(np.floor((times[-1] - times[0]) * fps + 1e-9)) + 1) / fps
    right = np.clip(np.searchsorted(times, grid), 1, len(times) - 1)
    left = right - 1
    return (
        np.where(grid - times[left] <= times[right] - grid, left, right) if len(times) > 1 else np.zeros(len(grid), int)
    )


def _rotations(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) (w, x, y, z)."""
    w, x, y, z = np.moveaxis(quat, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )


def place_bodies(model: mujoco.MjModel, data: mujoco.MjData, xpos: np.ndarray, xquat: np.ndarray) -> None:
    """Set the body and geom poses of ``data`` from body world poses, as ``mj_kinematics`` would for them.

    Only what drawing reads is set: ``xpos``, ``xquat``, ``xmat``, the poses of
    the geoms and sites, and (``mj_camlight``) of the lights and cameras.

    Args:
        model: The model the poses are of.
        data: Its data, changed in place.
        xpos: Body positions in the world [m], shape (nbody, 3).
        xquat: Body orientations (w, x, y, z), shape (nbody, 4).
    """
    body_mat = _rotations(xquat)
    data.xpos[:] = xpos
    data.xquat[:] = xquat
    data.xmat[:] = body_mat.reshape(model.nbody, 9)
    for kind, owner, pos, quat in (
        ("geom", model.geom_bodyid, model.geom_pos, model.geom_quat),
        ("site", model.site_bodyid, model.site_pos, model.site_quat),
    ):
        getattr(data, f"{kind}_xpos")[:] = xpos[owner] + np.einsum("nij,nj->ni", body_mat[owner], pos)
        getattr(data, f"{kind}_xmat")[:] = (body_mat[owner] @ _rotations(quat)).reshape(len(owner), 9)
    mujoco.mj_camlight(model, data)  # lights and cameras from the body poses (mj_kinematics alone leaves them at 0)


def _frames(
    model: mujoco.MjModel, frames: Frames, picks: np.ndarray, references: np.ndarray, renderer, overlays
) -> Iterator[np.ndarray]:
    data = mujoco.MjData(model)
    for n, (i, reference) in enumerate(zip(picks, references)):
        place_bodies(model, data, frames.xpos[i], frames.xquat[i])
        yield renderer.render(data, reference_pose=reference, overlay=None if overlays is None else overlays(n, i))


def result_overlays(result, chassis: int, fps: float) -> Callable[[int, int], Overlay]:
    """What video frame n (showing body frame i) draws of ``result``: trails, the push arrow, time and dl."""
    frames, t0 = result.frames, float(result.frames.t[0])
    trail = frames.xpos[:, chassis, :2]
    sensed = result.measurements is not None
    push = result.push

    def overlay(n: int, i: int) -> Overlay:
        t = t0 + n / fps
        trails = [(trail[: i + 1], _TRAIL_RGBA)]
        text = f"t = {t:5.2f} s   dl = {np.interp(t, result.t, result.dl):5.2f} cm"
        if sensed:
            shown = int(np.searchsorted(result.t, t + 1e-9))
            trails.append((result.estimate[:shown, :2], _ESTIMATE_RGBA))
            text += f"   believed dl = {np.interp(t, result.t, result.belief_dl):5.2f} cm"
        arrow = None
        if push is not None and push.time_s <= t < push.time_s + _ARROW_SHOWN_S:
            at = np.array([*(np.interp(push.time_s, frames.t, trail[:, k]) for k in range(2)), _ARROW_Z])
            direction = np.asarray(push.direction, dtype=float) / np.linalg.norm(push.direction)
            length = max(2.0 * push.requested_displacement_m, 0.3)
            arrow = (at - np.array([*direction * length, 0.0]), at)
        return Overlay(tuple(trails), arrow, text)

    return overlay


def write_result_video(path, env, result, fps: float, *, top_down: bool = False, width=480, height=480) -> int:
    """The video of a finished rollout of ``env`` (:func:`write_rollout_video` with :func:`result_overlays`).

    Args:
        path: The ``.mp4`` file.
        env: The rollout's env (``MecanumTrackEnv``).
        result: Its :class:`~mecanum_sim.runs.runner.RolloutResult` (with body frames).
        fps: Video frame rate [Hz].
        top_down: Look straight down on the chassis instead of the scene's oblique view.
        width, height: Frame size [px].
    """
    if result.frames is None or len(result.frames.t) == 0:
        raise RecordingError("the rollout sampled no body frames to make a video of; run it with a frame_rate")
    overlays = result_overlays(result, env.robot.index.body, fps)
    return write_rollout_video(
        path,
        env.model,
        result.frames,
        env.path.sample,
        fps,
        reference_path=env.reference_samples(),
        width=width,
        height=height,
        overlays=overlays,
        camera=_TOP_DOWN if top_down else {},
    )


def write_rollout_video(
    path: str | os.PathLike,
    model: mujoco.MjModel,
    frames: Frames | None,
    reference: Callable[[np.ndarray], np.ndarray],
    fps: float,
    *,
    reference_path: np.ndarray | None = None,
    width: int = 480,
    height: int = 480,
    overlays: Callable[[int, int], Overlay] | None = None,
    camera: dict | None = None,
) -> int:
    """Render a rollout's body frames at ``fps`` and write them as an H.264 MP4.

    Args:
        path: The ``.mp4`` file (replaced only once the new one is complete).
        model: The rollout's model (``env.unwrapped.model``).
        frames: The rollout's body frames (``result.frames``; the env's ``frame_rate``
            should be at least ``fps``, else frames repeat).
        reference: Reference poses at times, ``times (n,) [s] -> (n, 3)`` (``env.path.sample``).
        fps: Video frame rate [Hz].
        reference_path: Poses drawn as the path, shape (N, 2 or 3) (``env.reference_samples()``).
        width: Frame width [px].
        height: Frame height [px].
        overlays: ``(video frame n, body frame i) -> Overlay`` drawn on each frame, or None.
        camera: ``camera_distance`` / ``camera_azimuth`` / ``camera_elevation`` of the renderer, or None.

    Returns:
        The number of frames written.

    Raises:
        RecordingError: No frames were sampled, the ``video`` extra is missing, or the file cannot be written.
        RenderError: No headless OpenGL (EGL or OSMesa) works here.
    """
    from mecanum_sim.io.render import ChassisRenderer

    if frames is None or len(frames.t) == 0:
        raise RecordingError("the rollout sampled no body frames to make a video of; run it with a frame_rate")
    picks = video_frame_indices(frames.t, fps)
    references = reference(frames.t[0] + np.arange(len(picks)) / fps)
    view = dict(camera or {})
    with ChassisRenderer(model, width=width, height=height, reference_path=reference_path, **view) as renderer:
        return write_video(_frames(model, frames, picks, references, renderer, overlays), fps, path)
