"""How a step ends an episode: termination (off the path, a physics fault), truncation and success.

Every judgement reads the true errors: an estimate the robot believes never ends or saves an episode.
"""

from __future__ import annotations

import math

from mecanum_sim.physics.backends.base import StepOutcome

__all__ = ["EpisodeJudge"]


class EpisodeJudge:
    """Termination, truncation and ``is_success`` of one episode, step by step.

    Args:
        n_steps: Control periods of the episode.
        max_distance_error: Termination threshold [m], or None.
        success_distance_m, success_heading_rad: Largest errors over the last quarter for success [m], [rad].
    """

    def __init__(
        self, n_steps: int, max_distance_error: float | None, success_distance_m: float, success_heading_rad: float
    ) -> None:
        self.n_steps, self.max_distance_error = n_steps, max_distance_error
        self.success = (success_distance_m, success_heading_rad)
        #: Success is judged on the last quarter of the episode (after any start transient or push).
        self.success_from = int(math.ceil(0.75 * n_steps))
        self.reset()

    def reset(self) -> None:
        """A new episode."""
        self.tail_error = (0.0, 0.0)

    def judge(self, k: int, info: dict, outcome: StepOutcome) -> tuple[bool, bool]:
        """(terminated, truncated) after step ``k``; writes ``termination_reason``, ``fault``, ``is_success``."""
        terminated = False
        if outcome.fault is not None:
            terminated = True
            info["termination_reason"] = f"physics_fault: {outcome.fault.kind}"
            info["fault"] = outcome.fault.detail
        elif self.max_distance_error is not None and info["dl"] / 100.0 > self.max_distance_error:
            terminated = True
            info["termination_reason"] = "off_path"
        truncated = (not terminated) and k >= self.n_steps
        if truncated:
            info["termination_reason"] = "duration"
        if k >= self.success_from:
            self.tail_error = (
                max(self.tail_error[0], info["dl"] / 100.0),
                max(self.tail_error[1], abs(info["dphi"]) / 100.0),
            )
        if terminated or truncated:
            info["is_success"] = bool(
                truncated and self.tail_error[0] <= self.success[0] and self.tail_error[1] <= self.success[1]
            )
        return terminated, truncated
