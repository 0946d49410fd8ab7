"""Body poses sampled for visualisation by a :class:`FrameSampler` a physics backend calls on a global grid of
physics steps, so frames are evenly spaced across control periods."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mecanum_sim.errors import ConfigError


@dataclass
class Frames:
    """Sample times ``t`` [s] (F,), body positions ``xpos`` [m] (F, nbody, 3), orientations ``xquat`` (F, nbody, 4)."""

    t: np.ndarray
    xpos: np.ndarray
    xquat: np.ndarray


class FrameSampler:
    """Collects body poses every ``every`` (>= 1) physics steps."""

    def __init__(self, every: int) -> None:
        self.every = int(every)
        self._t: list[float] = []
        self._xpos: list[np.ndarray] = []
        self._xquat: list[np.ndarray] = []

    @classmethod
    def for_rate(cls, frame_rate: float | None, timestep_s: float) -> FrameSampler | None:
        """A sampler at ``frame_rate`` [Hz] rounded to whole physics steps (None: no frames)."""
        if frame_rate is None:
            return None
        if not np.isfinite(frame_rate) or frame_rate <= 0 or frame_rate > 1.0 / timestep_s + 1e-9:
            raise ConfigError(
                f"frame_rate must be a rate in (0, {1.0 / timestep_s:g}] Hz (at most one frame per physics step) "
                f"or None, got {frame_rate!r}."
            )
        return cls(max(1, int(round(1.0 / (frame_rate * timestep_s)))))

    def clear(self) -> None:
        """Forget every sample (a new episode, or a restored state)."""
        self._t, self._xpos, self._xquat = [], [], []

    def sample(self, t: float, backend) -> None:
        """Store the body poses of ``backend`` (anything with ``body_poses()``) at time ``t`` [s]."""
        xpos, xquat = backend.body_poses()
        self._t.append(t)
        self._xpos.append(xpos)
        self._xquat.append(xquat)

    @property
    def last_time(self) -> float | None:
        """Time of the latest sample [s], or None before the first."""
        return self._t[-1] if self._t else None

    def frames(self) -> Frames:
        """The samples so far as arrays."""
        return Frames(np.array(self._t), np.array(self._xpos), np.array(self._xquat))
