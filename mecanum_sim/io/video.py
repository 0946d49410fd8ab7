"""Writing rendered frames to an MP4 file (H.264), through the optional ``video`` extra.

``pip install 'mecanum-sim[video]'`` brings imageio with imageio-ffmpeg (which
ships its own ffmpeg binary, so no system ffmpeg is needed) and moviepy, which
Gymnasium's ``RecordVideo`` wrapper imports. Frames are streamed to ffmpeg one
by one, so a long rollout never holds its whole video in memory, and the file
appears only when complete (:func:`mecanum_sim.io.files.atomic_output`).

Example::

    frames = (renderer.render(data) for _ in range(100))  # (H, W, 3) uint8 each
    write_video(frames, fps=25.0, path="out.mp4")
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from mecanum_sim.errors import RecordingError
from mecanum_sim.io.files import atomic_output, check_output_file

__all__ = ["VIDEO_SUFFIXES", "check_video_file", "require_video_extra", "write_video"]

#: File suffixes :func:`write_video` writes.
VIDEO_SUFFIXES: tuple[str, ...] = (".mp4",)

_MISSING = (
    "Writing a video needs the 'video' extra: pip install 'mecanum-sim[video]' (imageio, imageio-ffmpeg, moviepy)."
)


def _check_frame(frame: np.ndarray, index: int, shape: tuple[int, ...] | None) -> np.ndarray:
    arr = np.asarray(frame)
    if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] != 3:
        raise RecordingError(
            f"Video frame {index} must be an (H, W, 3) uint8 RGB image (render_mode 'rgb_array'), "
            f"got {arr.dtype} of shape {arr.shape}."
        )
    if shape is not None and arr.shape != shape:
        raise RecordingError(
            f"Video frame {index} has shape {arr.shape}, the first frame {shape}: all frames must match."
        )
    return arr


def _even(frame: np.ndarray) -> np.ndarray:
    """Pad the last row/column once if needed: H.264 in yuv420p needs even sizes."""
    pad_h, pad_w = frame.shape[0] % 2, frame.shape[1] % 2
    if pad_h or pad_w:
        return np.pad(frame, ((0, pad_h), (0, pad_w), (0, 0)), mode="edge")
    return frame


def check_video_file(path: str | os.PathLike) -> Path:
    """Fail before any work if ``path`` is not a writable ``.mp4`` file.

    Raises:
        RecordingError: Another suffix, or the folder is missing or unwritable, or ``path`` is not a regular file.
    """
    target = Path(path)
    if target.suffix.lower() not in VIDEO_SUFFIXES:
        raise RecordingError(f"Video file '{target}' must end in {', '.join(VIDEO_SUFFIXES)}.")
    return check_output_file(target, "video", RecordingError)


def require_video_extra():
    """imageio's v2 API, with its ffmpeg plugin.

    Raises:
        RecordingError: The ``video`` extra is not installed (the message says how to install it).
    """
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg  # noqa: F401  (imageio's ffmpeg plugin needs it; fail here with the fix)
    except ImportError:
        raise RecordingError(_MISSING) from None
    return imageio


def write_video(frames: Iterable[np.ndarray], fps: float, path: str | os.PathLike) -> int:
    """Encode RGB frames as an H.264 MP4 (yuv420p: plays in browsers and players).

    Args:
        frames: (H, W, 3) uint8 images, all the same shape; any iterable (a generator streams).
            Odd sizes get one edge row/column more, as H.264 in yuv420p needs even ones.
        fps: Frame rate of the video [Hz], e.g. ``1 / control_period`` for one frame per step.
        path: Output file, ending in ``.mp4``; replaced only once the new one is complete.

    Returns:
        The number of frames written.

    Raises:
        RecordingError: The ``video`` extra is missing, the path or a frame is invalid,
            there are no frames, or the encoder failed (no partial file is left behind).
    """
    target = check_video_file(path)
    if not (np.isfinite(fps) and fps > 0.0):
        raise RecordingError(f"fps must be a positive frame rate [Hz], got {fps!r}.")
    imageio = require_video_extra()
    count = 0
    try:
        with atomic_output(target, "video", RecordingError) as temp:
            # macro_block_size=1: no rescaling by imageio (its default 16 would resize 480x270 etc.).
            writer = imageio.get_writer(
                temp,
                format="FFMPEG",
                mode="I",
                fps=float(fps),
                codec="libx264",
                pixelformat="yuv420p",
                macro_block_size=1,
            )
            try:
                shape = None
                for frame in frames:
                    arr = _check_frame(frame, count, shape)
                    shape = arr.shape
                    writer.append_data(_even(arr))
                    count += 1
            finally:
                # Always, not only on success as imageio's context manager does: ffmpeg must
                # have exited before the temporary file is removed, or it writes it anew.
                writer.close()
            if count == 0:
                raise RecordingError(f"No frames to write to '{target}'.")
    except RecordingError:
        raise
    except Exception as exc:  # ffmpeg failures surface as OSError/RuntimeError/BrokenPipeError
        raise RecordingError(f"Writing video '{target}' failed: {exc}") from None
    return count
