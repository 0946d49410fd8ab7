"""Belief metrics: what the robot believed about its tracking, beside the true metrics of ``task.metrics``.

The true tracking error (``Metrics.dl_peak`` etc.) stays the primary number. These say how far the estimate
the controller acted on was from the truth, and how good the robot believed its tracking to be:

* ``belief_dl_peak``, ``belief_dphi_peak``: peak |error of the estimate against the reference| after
  settling (the true errors' settling window), in the units of dl and dphi (cm, 0.01 rad);
* ``estimate_error_peak_m``, ``estimate_error_rms_m``: peak and RMS distance between the estimated and the
  true position over the whole run [m]; ``estimate_heading_error_peak_rad``: peak |heading error| [rad];
* ``estimate_error_final_m``: that distance at the end [m].
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from mecanum_sim.task.metrics import SettleRule

__all__ = ["BELIEF_METRIC_LABELS", "BeliefMetrics", "compute_belief_metrics"]


@dataclass(frozen=True)
class BeliefMetrics:
    """Belief metrics of one rollout (see the module docstring)."""

    belief_dl_peak: float
    belief_dphi_peak: float
    estimate_error_peak_m: float
    estimate_error_rms_m: float
    estimate_heading_error_peak_rad: float
    estimate_error_final_m: float

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}


#: Column label and unit of every belief metric.
BELIEF_METRIC_LABELS: dict[str, tuple[str, str]] = {
    "belief_dl_peak": ("believed dl peak |dl| (estimate vs reference)", "cm"),
    "belief_dphi_peak": ("believed dphi peak |dphi| (estimate vs reference)", "0.01 rad"),
    "estimate_error_peak_m": ("estimate position error peak", "m"),
    "estimate_error_rms_m": ("estimate position error RMS", "m"),
    "estimate_heading_error_peak_rad": ("estimate heading error peak", "rad"),
    "estimate_error_final_m": ("estimate position error at the end", "m"),
}


def compute_belief_metrics(
    t: np.ndarray,
    dl: np.ndarray,
    dphi: np.ndarray,
    belief_dl: np.ndarray,
    belief_dphi: np.ndarray,
    estimate_error: np.ndarray,
    rule: SettleRule = SettleRule(),
) -> BeliefMetrics:
    """Belief metrics from a rollout's series at the control samples.

    Args:
        t: Sample times [s], (K+1,).
        dl, dphi: True Eq. 29 errors (they define the settling window), (K+1,).
        belief_dl, belief_dphi: The estimate's errors against the reference, (K+1,).
        estimate_error: Estimate minus truth [m, m, rad], (K+1, 3).
        rule: The settling rule of the true metrics.
    """
    i0 = rule.settling_index(t, dl, dphi)
    distance = np.hypot(estimate_error[:, 0], estimate_error[:, 1])
    return BeliefMetrics(
        belief_dl_peak=float(np.max(np.abs(belief_dl[i0:]))),
        belief_dphi_peak=float(np.max(np.abs(belief_dphi[i0:]))),
        estimate_error_peak_m=float(distance.max()),
        estimate_error_rms_m=float(np.sqrt(np.mean(distance**2))),
        estimate_heading_error_peak_rad=float(np.max(np.abs(estimate_error[:, 2]))),
        estimate_error_final_m=float(distance[-1]),
    )
