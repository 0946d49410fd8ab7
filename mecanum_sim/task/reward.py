"""Rewards of the tracking task: a bounded tolerance reward, and the negative error of ``-v0``.

The tracking reward (``reward="tracking"``, every ``-v1`` task) is in [0, 1]
per step, dm_control style: each error gets a tolerance score that is 1 while
the error is within ``bound`` and falls off with a long (Cauchy) tail, to 0.1 at
``bound + margin``, so a policy far from the path still sees which way is
better. The step reward is the weighted mean of the distance and heading
scores::

    r_d = tolerance(|p_ref - p|, bound_d, margin_d),  r_h = tolerance(|phi_ref - phi|, bound_h, margin_h)
    reward = (w_d r_d + w_h r_h) / (w_d + w_h)

Because every step earns >= 0 and an episode that ends early (off the path,
a physics fault) earns nothing for the steps it does not run, ending an
episode early is never better than staying on the path.

``reward="error_penalty"`` is the reward of ``MecanumTrack-v0``:
``-w_d |p_ref - p| - w_h |phi_ref - phi|`` [m, rad], unbounded and negative;
it rewards leaving early and is kept only so ``-v0`` results stay comparable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mecanum_sim.errors import ConfigError

__all__ = ["REWARDS", "TrackingReward", "tolerance"]

#: Reward names the env accepts.
REWARDS = ("tracking", "error_penalty")


def tolerance(x: float, bound: float, margin: float, value_at_margin: float = 0.1) -> float:
    """1 for ``0 <= x <= bound``, then ``1 / (1 + (s d)^2)`` with ``d = (x - bound) / margin``.

    ``s`` is chosen so the score is ``value_at_margin`` at ``x = bound + margin``
    (dm_control's ``long_tail`` sigmoid).
    """
    if x <= bound:
        return 1.0
    scale = np.sqrt(1.0 / value_at_margin - 1.0)
    d = (x - bound) / margin
    return float(1.0 / (1.0 + (scale * d) ** 2))


@dataclass(frozen=True)
class TrackingReward:
    """The reward of one step from the distance and heading errors.

    Attributes:
        kind: ``"tracking"`` (bounded, in [0, 1]) or ``"error_penalty"`` (``-v0``).
        distance_weight, heading_weight: Weights w_d [1/m for error_penalty], w_h [1/rad].
        distance_bound_m, distance_margin_m: Tolerance of the distance error [m].
        heading_bound_rad, heading_margin_rad: Tolerance of the heading error [rad].
    """

    kind: str = "tracking"
    distance_weight: float = 1.0
    heading_weight: float = 0.5
    distance_bound_m: float = 0.01
    distance_margin_m: float = 0.5
    heading_bound_rad: float = 0.01
    heading_margin_rad: float = 0.5

    def __post_init__(self) -> None:
        if self.kind not in REWARDS:
            raise ConfigError(f"Unknown reward {self.kind!r}. Available: {', '.join(REWARDS)}.")
        for name in ("distance_weight", "heading_weight", "distance_bound_m", "heading_bound_rad"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ConfigError(f"reward {name} must be a finite number >= 0, got {value!r}.")
        for name in ("distance_margin_m", "heading_margin_rad"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ConfigError(f"reward {name} must be a finite number > 0, got {value!r}.")
        if self.distance_weight + self.heading_weight <= 0:
            raise ConfigError("reward weights must not both be 0.")

    @property
    def bounds(self) -> tuple[float, float]:
        """(lowest, highest) reward of one step (the ``error_penalty`` one is unbounded below)."""
        return (0.0, 1.0) if self.kind == "tracking" else (-np.inf, 0.0)

    def terms(self, distance_m: float, heading_rad: float) -> dict[str, float]:
        """The reward terms ``reward_distance`` and ``reward_heading``; the reward is their sum."""
        wd, wh = self.distance_weight, self.heading_weight
        if self.kind == "error_penalty":
            return {"reward_distance": -wd * distance_m, "reward_heading": -wh * abs(heading_rad)}
        rd = tolerance(distance_m, self.distance_bound_m, self.distance_margin_m)
        rh = tolerance(abs(heading_rad), self.heading_bound_rad, self.heading_margin_rad)
        return {"reward_distance": wd * rd / (wd + wh), "reward_heading": wh * rh / (wd + wh)}
