"""What the env shows: rendered frames (``env.render()``) and the body poses sampled for recordings."""

from __future__ import annotations

import gymnasium as gym

__all__ = ["ViewsMixin"]


class ViewsMixin:
    """``render``, ``close`` and the frame sampling of :class:`~mecanum_sim.task.env.MecanumTrackEnv`."""

    def _start_frames(self) -> None:
        self.frames = None
        if self._sampler is not None:
            self._sampler.clear()
            self._sampler.sample(self.time, self.physics)

    def _finish_frames(self) -> None:
        s = self._sampler
        if s is not None:
            if s.last_time < self.time - 1e-9:  # the episode's end is always a frame
                s.sample(self.time, self.physics)
            self.frames = s.frames()

    def render(self):
        """A frame of the current state in ``render_mode`` (RGB uint8 or metric depth), or None for ``"human"``.

        The camera follows the chassis; the reference path and the current reference pose are drawn
        (``mecanum_sim.io.render.ChassisRenderer``).
        """
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' to the env.")
            return None
        if self._renderer is None:
            from mecanum_sim.io.render import ChassisRenderer

            width, height = self._render_size
            self._renderer = ChassisRenderer(
                self.model, mode=self.render_mode, width=width, height=height, reference_path=self.reference.samples()
            )
        self.physics.body_poses()  # make the body poses current (the kinematic backend places them)
        return self._renderer.render(self.data, reference_pose=self.reference.pose(self._k))

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()
