"""Choosing and opening an OpenGL backend for offscreen MuJoCo rendering (EGL, OSMesa or GLFW).

The chosen backend's context is opened directly (``mujoco.egl``, ...), whatever MuJoCo bound at import.
:func:`select_gl_backend` honours ``MUJOCO_GL``; otherwise it probes each candidate in a fresh interpreter (PyOpenGL
loads one platform per process) and writes the first that works to ``MUJOCO_GL`` for later calls and subprocesses.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from typing import Any

from mecanum_sim.errors import MecanumSimError

#: OpenGL backends MuJoCo's Python package can open on Linux, and how to get each one working.
GL_BACKEND_FIXES: dict[str, str] = {
    "egl": "install an EGL driver (Debian/Ubuntu: apt-get install libegl1 libegl-mesa0, or the NVIDIA driver)",
    "osmesa": "install software OpenGL (Debian/Ubuntu: apt-get install libosmesa6)",
    "glfw": "needs a working display (DISPLAY or WAYLAND_DISPLAY); headless, set MUJOCO_GL=egl or osmesa",
}

_PROBE = """
import importlib, sys, mujoco
context = importlib.import_module("mujoco." + sys.argv[1]).GLContext(8, 8)
context.make_current()
mujoco.MjrContext(mujoco.MjModel.from_xml_string("<mujoco/>"), 100).free()
context.free()
"""


class RenderError(MecanumSimError, RuntimeError):
    """No OpenGL backend works, the viewer needs a display, or a closed renderer was used."""


def has_display() -> bool:
    """Whether a window can be opened: an X11/Wayland display on Linux, always elsewhere."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def failure_message(failures: dict[str, str]) -> str:
    """One error message for backends that failed, with the reason and the fix for each."""
    tried = "; ".join(f"{name}: {reason} (fix: {GL_BACKEND_FIXES[name]})" for name, reason in failures.items())
    choose = f"Choose one with MUJOCO_GL={'|'.join(GL_BACKEND_FIXES)}."
    return f"No OpenGL backend for rendering works. Tried {', '.join(failures)}. {tried}. {choose}"


def probe(backend: str) -> str | None:
    """Open an 8x8 context of ``backend`` in a fresh interpreter: None if it works, else the reason."""
    env = {**os.environ, "MUJOCO_GL": backend}
    env.pop("PYOPENGL_PLATFORM", None)  # set in this process by a backend already loaded; each backend sets its own
    try:
        run = subprocess.run(
            [sys.executable, "-c", _PROBE, backend], env=env, capture_output=True, text=True, timeout=120
        )
    except subprocess.TimeoutExpired:
        return "timed out opening a context"
    if run.returncode == 0:
        return None
    lines = [line for line in run.stderr.strip().splitlines() if line.strip()]
    return lines[-1] if lines else f"exit code {run.returncode}"


def select_gl_backend() -> str:
    """The OpenGL backend for offscreen rendering: ``MUJOCO_GL``, else the first of (glfw with a display,) egl,
    osmesa that opens a context (only ``PYOPENGL_PLATFORM`` if set); RenderError lists each failure and its fix."""
    explicit = os.environ.get("MUJOCO_GL", "").strip().lower()
    if explicit:
        if explicit not in GL_BACKEND_FIXES:
            raise RenderError(
                f"MUJOCO_GL={explicit!r} is not a rendering backend. Available: {', '.join(GL_BACKEND_FIXES)}."
            )
        return explicit
    candidates = ("glfw", "egl", "osmesa") if has_display() else ("egl", "osmesa")
    pinned = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    if pinned in candidates:
        candidates = (pinned,)
    failures: dict[str, str] = {}
    for backend in candidates:
        reason = probe(backend)
        if reason is None:
            os.environ["MUJOCO_GL"] = backend
            return backend
        failures[backend] = reason
    raise RenderError(failure_message(failures))


def open_gl_context(backend: str, max_width: int, max_height: int) -> Any:
    """A current OpenGL context of ``backend`` (``mujoco.<backend>.GLContext``) the caller frees, or RenderError."""
    try:
        context = importlib.import_module(f"mujoco.{backend}").GLContext(max_width, max_height)
        context.make_current()
    except Exception as exc:  # ImportError, RuntimeError, PyOpenGL errors: all mean this backend is unusable
        raise RenderError(failure_message({backend: f"{type(exc).__name__}: {exc}"})) from None
    return context
