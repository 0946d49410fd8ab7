"""Snapshots of an episode for what-if rollouts: ``env.get_state()`` and ``env.set_state(state)``.

A snapshot holds the control step, the backend's physics snapshot and a copy of the perception (sensor noise
generators, estimator history), so restoring it on this env, or on another made with the same arguments,
continues bit-identically. Recorded frames are not part of it.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

from mecanum_sim.errors import ConfigError

__all__ = ["EnvState", "SnapshotMixin"]


@dataclass(frozen=True)
class EnvState:
    """What :meth:`SnapshotMixin.get_state` returns: step, episode flag, physics and perception snapshots."""

    k: int
    done: bool
    physics: Any
    scenario: tuple
    perception: Any = None


class SnapshotMixin:
    """``get_state`` / ``set_state`` of :class:`~mecanum_sim.task.env.MecanumTrackEnv`."""

    def get_state(self) -> EnvState:
        """Snapshot of the episode (physics, perception and bookkeeping)."""
        perception = copy.deepcopy(self.perception.__dict__)
        return EnvState(self._k, self._done, self.physics.get_state(), self._scenario(), perception)

    def _scenario(self) -> tuple:
        """What must match for a snapshot to be restored here."""
        return (
            self.backend,
            self.path.name,
            self.path.description,
            self.variant,
            self.xml_file,
            self.floor_friction,
            self.control_period,
            self.n_steps,
            self.nominal_disturbance,
            self.randomization,
            self.feedback,
            self.sensors,
            self.actuation_delay,
        )

    def set_state(self, state: EnvState) -> None:
        """Restore a :meth:`get_state` snapshot (frame sampling restarts empty)."""
        if not isinstance(state, EnvState):
            raise TypeError(f"set_state() needs an EnvState from get_state(), got {type(state).__name__}")
        if state.scenario != self._scenario():
            raise ConfigError(
                "this EnvState comes from an env with other arguments (backend, path, model, period, duration, push "
                "or sensing); restore it on an env made with the same arguments."
            )
        if not (isinstance(state.k, int) and 0 <= state.k <= self.n_steps):
            raise ConfigError(f"EnvState step {state.k!r} is outside this episode's 0..{self.n_steps}.")
        self.physics.set_state(state.physics)
        self.perception.__dict__.update(copy.deepcopy(state.perception))
        self._k = state.k
        self._done = state.done
        self._start_frames()
