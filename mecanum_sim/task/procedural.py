"""Seeded procedural paths: smooth random closed curves no controller or ANFIS was tuned or trained on.

A path is ``procedural:<seed>``. Position and heading are each a sum of ``HARMONICS`` random Fourier terms
over one period ``PERIOD_S``, ``p(t) = sum_k a_k cos(k w t) + b_k sin(k w t)`` with amplitudes falling as
``1/k^2``, so the curve is smooth and closed and its velocity is analytic. The heading is drawn independently
of the direction of travel, so the chassis strafes, turns in place and drives forward in turn. The curve is
then scaled so that its peak speed, acceleration and turn rate stay inside ``LIMITS`` (within the wheel-speed
limit of the default chassis), and the robot starts on it.
"""

from __future__ import annotations

import numpy as np

from mecanum_sim.errors import PathError
from mecanum_sim.task.paths import PREFIXES, Path

__all__ = ["PREFIX", "LIMITS", "procedural_path", "is_procedural"]

PREFIX = "procedural:"
PERIOD_S = 30.0
HARMONICS = 3
#: Peak speed [m/s], acceleration [m/s^2], turn rate [rad/s] and heading excursion [rad] of a procedural path.
LIMITS = {"speed": 0.4, "accel": 0.25, "turn_rate": 0.4, "heading": 1.5}
_W = 2 * np.pi / PERIOD_S


class _Fourier:
    """``t -> poses`` or (with ``order=1``) velocities of the coefficient arrays (3, K) (picklable)."""

    def __init__(self, a: np.ndarray, b: np.ndarray, offset: np.ndarray, order: int) -> None:
        self.a, self.b, self.offset, self.order = a, b, offset, order

    def __call__(self, t: np.ndarray) -> np.ndarray:
        k = np.arange(1, self.a.shape[1] + 1)
        phase = np.outer(np.asarray(t, dtype=float), k * _W)  # (n, K)
        if self.order == 0:
            return np.cos(phase) @ self.a.T + np.sin(phase) @ self.b.T + self.offset
        return (-np.sin(phase) * (k * _W)) @ self.a.T + (np.cos(phase) * (k * _W)) @ self.b.T


def _peak(a: np.ndarray, b: np.ndarray, order: int, t: np.ndarray) -> np.ndarray:
    """Peak magnitude of derivative ``order`` (xy as a vector, heading alone) over ``t``: (2,)."""
    k = np.arange(1, a.shape[1] + 1) * _W
    phase = np.outer(t, k)
    gain = k**order
    d = (np.cos(phase + order * np.pi / 2) * gain) @ a.T + (np.sin(phase + order * np.pi / 2) * gain) @ b.T
    return np.array([np.hypot(d[:, 0], d[:, 1]).max(), np.abs(d[:, 2]).max()])


def procedural_path(seed: int) -> Path:
    """The procedural path of ``seed`` (a non-negative integer)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise PathError(f"a procedural path's seed must be a non-negative integer, got {seed!r}")
    rng = np.random.default_rng([int(seed), 0x9A7B])
    falloff = 1.0 / np.arange(1, HARMONICS + 1) ** 2
    a, b = (rng.normal(size=(3, HARMONICS)) * falloff for _ in range(2))
    t = np.linspace(0.0, PERIOD_S, 1201)
    speed, turn = _peak(a, b, 1, t)
    accel, _ = _peak(a, b, 2, t)
    heading = np.abs(_Fourier(a, b, np.zeros(3), 0)(t)[:, 2]).max()
    xy_scale = min(LIMITS["speed"] / speed, LIMITS["accel"] / accel)
    phi_scale = min(LIMITS["turn_rate"] / turn, LIMITS["heading"] / heading)
    scale = np.array([[xy_scale], [xy_scale], [phi_scale]])
    a, b = a * scale, b * scale
    poses = _Fourier(a, b, np.zeros(3), 0)
    start = tuple(float(v) for v in poses(np.zeros(1))[0])
    return Path(
        name=f"{PREFIX}{int(seed)}",
        pose_fn=poses,
        velocity_fn=_Fourier(a, b, np.zeros(3), 1),
        start_pose=start,
        default_disturbance_m=0.1,
        description=f"procedural path {int(seed)}: smooth random closed curve, strafing and turning",
    )


def is_procedural(name: object) -> bool:
    """True for a ``procedural:<seed>`` name."""
    return isinstance(name, str) and name.startswith(PREFIX)


def parse(name: str) -> Path:
    """The path of a ``procedural:<seed>`` name."""
    text = name[len(PREFIX) :]
    if not text.isdigit():
        raise PathError(f"invalid procedural path {name!r}; write {PREFIX}<seed> with a non-negative integer seed")
    return procedural_path(int(text))


PREFIXES[PREFIX] = parse
