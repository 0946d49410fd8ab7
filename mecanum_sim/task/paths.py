"""Reference paths: the paper's Path I (circle, Eq. 33) and Path II (infinity, Eq. 34), and user paths.

A :class:`Path` maps time [s] to the reference pose ``[x, y, phi]`` [m, m, rad]
of the chassis reference point P in the world frame, and to its velocity
``[x_dot, y_dot, phi_dot]``. Besides the geometry it carries what the paper
ties to each path: the start pose of the robot, the fixed weight ratio q of
the traditional MPC, the range the ANFIS-MPC clips q to, and the push of the
disturbance experiment.

User paths:

* :meth:`Path.from_callable`: any ``t -> pose`` (scalar ``t``); the velocity is
  the central difference of the poses (step 1e-4 s) unless a ``velocity``
  callable is given.
* :meth:`Path.from_csv`: a CSV file with the columns ``t, x, y, phi`` (read by
  :func:`mecanum_sim.task.path_csv.read_path_csv`). Poses are interpolated by a
  cubic spline (heading unwrapped first, so a jump from +pi to -pi in the file
  is a small turn, not a spin), velocities are the spline's derivative. Outside
  ``[t_first, t_last]`` the pose holds its end value and the velocity is 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from mecanum_sim.errors import PathError
from mecanum_sim.physics.kinematics import wrap_angle
from mecanum_sim.registry import PATHS
from mecanum_sim.task.path_csv import read_path_csv

__all__ = ["Path", "PathError", "PAPER_PATHS", "get_path", "circle", "infinity", "line", "spin", "tight"]


_FD_STEP_S = 1e-4


class _SplinePoses:
    """Poses of a CSV path: the spline inside ``[lo, hi]``, the end poses held outside (picklable)."""

    def __init__(self, spline, lo: float, hi: float) -> None:
        self.spline, self.lo, self.hi = spline, lo, hi

    def __call__(self, t: np.ndarray) -> np.ndarray:
        out = self.spline(np.clip(t, self.lo, self.hi))
        out[:, 2] = wrap_angle(out[:, 2])
        return out


class _SplineVelocities(_SplinePoses):
    """Velocities of a CSV path: the spline's derivative inside ``[lo, hi]``, zero outside."""

    def __call__(self, t: np.ndarray) -> np.ndarray:
        out = self.spline(np.clip(t, self.lo, self.hi))
        out[(t < self.lo) | (t > self.hi)] = 0.0
        return out


@dataclass(frozen=True)
class Path:
    """A reference trajectory ``t -> [x, y, phi]`` with the paper's per-path settings.

    Attributes:
        name: Short name (``circle``, ``infinity``, the CSV file stem, ``custom``).
        pose_fn: Vectorised ``times (n,) -> poses (n, 3)``.
        velocity_fn: Vectorised ``times (n,) -> velocities (n, 3)``.
        start_pose: Where the robot starts, ``[x, y, phi]`` (default: the pose at t=0).
        default_q: Weight ratio q of the traditional (fixed-weight) MPC on this path.
        q_range: (low, high) range ANFIS-MPC clips q to.
        default_disturbance_m: The paper's push in X at t = 10 s [m] (0 = none).
        description: One line for tables and recordings.
        time_span: (first, last) time a CSV path covers [s]; None if unbounded.
    """

    name: str
    pose_fn: Callable[[np.ndarray], np.ndarray] = field(repr=False)
    velocity_fn: Callable[[np.ndarray], np.ndarray] = field(repr=False)
    start_pose: tuple[float, float, float]
    default_q: float = 25.0
    q_range: tuple[float, float] = (13.0, 50.0)
    default_disturbance_m: float = 0.0
    description: str = ""
    time_span: tuple[float, float] | None = None

    def sample(self, times: Any) -> np.ndarray:
        """Reference poses at ``times`` [s], shape (n, 3)."""
        t = np.atleast_1d(np.asarray(times, dtype=float))
        return np.asarray(self.pose_fn(t), dtype=float).reshape(t.shape[0], 3)

    def pose(self, t: float) -> np.ndarray:
        """Reference pose at one time ``t`` [s], shape (3,)."""
        return self.sample(np.array([float(t)]))[0]

    def velocity(self, times: Any) -> np.ndarray:
        """Reference velocity ``[x_dot, y_dot, phi_dot]`` at ``times`` [s], shape (n, 3)."""
        t = np.atleast_1d(np.asarray(times, dtype=float))
        return np.asarray(self.velocity_fn(t), dtype=float).reshape(t.shape[0], 3)

    # ------------------------------------------------------------------ builders
    @classmethod
    def from_callable(
        cls,
        fn: Callable[[float], Any],
        *,
        velocity: Callable[[float], Any] | None = None,
        name: str = "custom",
        start_pose: Any = None,
        default_q: float = 25.0,
        q_range: tuple[float, float] = (13.0, 50.0),
        default_disturbance_m: float = 0.0,
    ) -> Path:
        """A path from a Python callable ``t -> [x, y, phi]`` (``t`` a float, seconds).

        Raises:
            PathError: if the callable fails at t = 0 or does not return 3 finite numbers.
        """
        if not callable(fn):
            raise PathError(f"path must be 'circle', 'infinity', a CSV file or a callable t -> [x, y, phi]; got {fn!r}")

        def call(f: Callable[[float], Any], t: float, what: str) -> np.ndarray:
            try:
                value = np.asarray(f(float(t)), dtype=float).reshape(-1)
            except Exception as exc:  # the user's code: report it as a path error
                raise PathError(f"path {what} failed at t={t:g} s: {type(exc).__name__}: {exc}") from exc
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise PathError(
                    f"path {what} must return 3 finite numbers [x, y, phi] at every t; "
                    f"at t={t:g} s it returned {value.tolist()}"
                )
            return value

        def poses(t: np.ndarray) -> np.ndarray:
            return np.array([call(fn, ti, "callable") for ti in t]).reshape(-1, 3)

        if velocity is not None:

            def velocities(t: np.ndarray) -> np.ndarray:
                return np.array([call(velocity, ti, "velocity callable") for ti in t]).reshape(-1, 3)
        else:

            def velocities(t: np.ndarray) -> np.ndarray:
                fwd, back = poses(t + _FD_STEP_S), poses(t - _FD_STEP_S)
                diff = fwd - back
                diff[:, 2] = wrap_angle(diff[:, 2])
                return diff / (2 * _FD_STEP_S)

        first = call(fn, 0.0, "callable")
        start = first if start_pose is None else _check_pose(start_pose)
        return cls(
            name,
            poses,
            velocities,
            tuple(float(v) for v in start),
            float(default_q),
            _check_range(q_range),
            float(default_disturbance_m),
            f"user callable {name}",
        )

    @classmethod
    def from_csv(cls, file: str | FilePath, **kwargs: Any) -> Path:
        """A path from a CSV file with columns ``t, x, y, phi`` (see the module docstring).

        Keyword arguments are those of :meth:`from_callable` (except ``velocity``).

        Raises:
            PathError: naming the file (and row) if it is missing, unreadable or invalid.
        """
        from scipy.interpolate import CubicSpline

        unknown = set(kwargs) - {"start_pose", "name", "default_q", "q_range", "default_disturbance_m"}
        if unknown:
            raise TypeError(f"Path.from_csv() got unexpected keyword argument(s) {sorted(unknown)}")
        file = FilePath(file)
        arr = read_path_csv(file)
        t_knots = arr[:, 0]
        xyz = arr[:, 1:].copy()
        xyz[:, 2] = np.unwrap(xyz[:, 2])
        spline = CubicSpline(t_knots, xyz, axis=0, bc_type="not-a-knot")
        lo, hi = float(t_knots[0]), float(t_knots[-1])
        poses = _SplinePoses(spline, lo, hi)
        start_pose = kwargs.get("start_pose")
        start = poses(np.array([lo]))[0] if start_pose is None else _check_pose(start_pose)
        return cls(
            kwargs.get("name", file.stem),
            poses,
            _SplineVelocities(spline.derivative(), lo, hi),
            tuple(float(v) for v in start),
            float(kwargs.get("default_q", 25.0)),
            _check_range(kwargs.get("q_range", (13.0, 50.0))),
            float(kwargs.get("default_disturbance_m", 0.0)),
            f"CSV {file.name} ({len(arr)} rows, t {lo:g}..{hi:g} s)",
            (lo, hi),
        )


def _check_pose(pose: Any) -> np.ndarray:
    arr = np.asarray(pose, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise PathError(f"start_pose must be 3 finite numbers [x, y, phi], got {pose!r}")
    return arr


def _check_range(q_range: Any) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in q_range)
    except (TypeError, ValueError):
        raise PathError(f"q_range must be a pair (low, high) with 0 < low <= high, got {q_range!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
        raise PathError(f"q_range must be a pair (low, high) with 0 < low <= high, got {q_range!r}")
    return lo, hi


_W = 2 * np.pi / 30.0  # both paper paths have a 30 s period


def _circle_pose(t: np.ndarray) -> np.ndarray:
    return np.stack([2.5 * np.sin(_W * t), 3.5 - 2.5 * np.cos(_W * t), np.full_like(t, 0.5)], axis=1)


def _circle_vel(t: np.ndarray) -> np.ndarray:
    return np.stack([2.5 * _W * np.cos(_W * t), 2.5 * _W * np.sin(_W * t), np.zeros_like(t)], axis=1)


def _infinity_pose(t: np.ndarray) -> np.ndarray:
    return np.stack([1.1 + 0.7 * np.sin(_W * t), 0.9 + 0.7 * np.sin(2 * _W * t), np.full_like(t, 0.5)], axis=1)


def _infinity_vel(t: np.ndarray) -> np.ndarray:
    return np.stack([0.7 * _W * np.cos(_W * t), 1.4 * _W * np.cos(2 * _W * t), np.zeros_like(t)], axis=1)


def circle() -> Path:
    """Path I (paper Eq. 33): radius 2.5 m about (0, 3.5), 30 s a lap, phi = 0.5 rad; start [0, 0, 0]; q = 25."""
    return Path("circle", _circle_pose, _circle_vel, (0.0, 0.0, 0.0), 25.0, (13.0, 50.0), 0.2, "Path I: circle, Eq. 33")


def infinity() -> Path:
    """Path II (paper Eq. 34): figure eight 1.4 m x 1.4 m, 30 s, phi = 0.5 rad; start [1.1, 0.6, 0]; q = 15 (9-15)."""
    return Path(
        "infinity", _infinity_pose, _infinity_vel, (1.1, 0.6, 0.0), 15.0, (9.0, 15.0), 0.1, "Path II: infinity, Eq. 34"
    )


def _vector_path(name: str, pose_fn, vel_fn, description: str) -> Path:
    """A built-in path beyond the paper: starts on the path, the circle's MPC settings, no push."""
    start = tuple(float(v) for v in pose_fn(np.zeros(1))[0])
    return Path(name, pose_fn, vel_fn, start, 25.0, (13.0, 50.0), 0.0, description)


def _line_pose(t: np.ndarray) -> np.ndarray:
    return np.stack([np.zeros_like(t), 0.3 * t, np.zeros_like(t)], axis=1)


def _line_vel(t: np.ndarray) -> np.ndarray:
    return np.stack([np.zeros_like(t), np.full_like(t, 0.3), np.zeros_like(t)], axis=1)


_SPIN_W = 2 * np.pi / 15.0


def _spin_pose(t: np.ndarray) -> np.ndarray:
    return np.stack([1.5 * np.sin(_W * t), 1.5 - 1.5 * np.cos(_W * t), wrap_angle(_SPIN_W * t)], axis=1)


def _spin_vel(t: np.ndarray) -> np.ndarray:
    return np.stack([1.5 * _W * np.cos(_W * t), 1.5 * _W * np.sin(_W * t), np.full_like(t, _SPIN_W)], axis=1)


_TIGHT_W = 2 * np.pi / 6.0


def _tight_pose(t: np.ndarray) -> np.ndarray:
    return np.stack([0.5 * np.sin(_TIGHT_W * t), 0.5 - 0.5 * np.cos(_TIGHT_W * t), np.full_like(t, 0.5)], axis=1)


def _tight_vel(t: np.ndarray) -> np.ndarray:
    return np.stack(
        [0.5 * _TIGHT_W * np.cos(_TIGHT_W * t), 0.5 * _TIGHT_W * np.sin(_TIGHT_W * t), np.zeros_like(t)], axis=1
    )


def line() -> Path:
    """Strafe: along world +Y at 0.3 m/s with phi = 0 (purely sideways); starts on the path."""
    return _vector_path("line", _line_pose, _line_vel, "strafe along +Y at 0.3 m/s, phi = 0")


def spin() -> Path:
    """Spin: a 1.5 m circle in 30 s while the heading turns twice; starts on the path."""
    return _vector_path("spin", _spin_pose, _spin_vel, "1.5 m circle, heading turning 2 turns in 30 s")


def tight() -> Path:
    """Tight turn: a 0.5 m circle every 6 s (0.52 m/s, 83 % of the diagonal wheel-speed limit); starts on the path."""
    return _vector_path("tight", _tight_pose, _tight_vel, "0.5 m circle in 6 s, near the wheel-speed limit")


#: The paper's two paths (the ones its ANFIS files and published tables exist for).
PAPER_PATHS: dict[str, Callable[[], Path]] = {"circle": circle, "infinity": infinity}
for _name, _factory in (*PAPER_PATHS.items(), ("line", line), ("spin", spin), ("tight", tight)):
    if _name not in PATHS:
        PATHS.register(_name, _factory, _factory.__doc__.split(":")[0])


#: Name prefix -> parser of path families named ``<prefix><argument>`` (e.g. ``procedural:<seed>``).
PREFIXES: dict[str, Callable[[str], Path]] = {}


def get_path(spec: Any) -> Path:
    """Resolve ``"circle"``, ``"infinity"``, a :class:`Path`, a callable ``t -> pose``, a family name or a CSV file.

    Raises:
        PathError: for an unknown name (listing the valid ones) or an invalid CSV/callable.
    """
    if isinstance(spec, Path):
        return spec
    if isinstance(spec, str) and spec in PATHS:
        return PATHS.get(spec)()
    for prefix, parse in PREFIXES.items():
        if isinstance(spec, str) and spec.startswith(prefix):
            return parse(spec)
    if isinstance(spec, (str, FilePath)):
        text = str(spec)
        if text.lower().endswith(".csv") or FilePath(text).is_file():
            return Path.from_csv(text)
        families = "".join(f", {prefix}<seed>" for prefix in PREFIXES)
        raise PathError(
            f"unknown path {text!r}; valid: {', '.join(PATHS)}{families}, a CSV file (columns t, x, y, phi) "
            "or a callable t -> [x, y, phi]"
        )
    if callable(spec):
        return Path.from_callable(spec)
    raise PathError(
        f"path must be {', '.join(PATHS)}, a CSV file or a callable t -> [x, y, phi]; got {type(spec).__name__}"
    )
