"""The paper's tracking metrics (Sec. 4.2, Eq. 32) over the settled part of the Eq. 29 errors (cm, 0.01 rad).

"Maximum fluctuation difference" is peak |e| (``dl_peak``, ``dphi_peak``); "peak difference between the up and down
fluctuations" is max(e) - min(e) (``*_peak_to_peak``), of the signed dl (the paper's Table 5 has peak-to-peak > peak,
so its dl was signed); P_or = (e_t - e_o) / e_t (Eq. 32). :class:`SettleRule` makes "settled" precise: from the
earliest sample after which |e| stays within ``band_factor`` times its peak over the last ``tail_fraction`` of the
run (at least ``min_band``), for dl and dphi both; a fixed ``settle_time_s`` overrides it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from mecanum_sim.errors import ConfigError


@dataclass(frozen=True)
class SettleRule:
    """When the error counts as settled: ``band_factor`` >= 1, ``tail_fraction`` in (0, 1), ``min_band`` [cm,
    0.01 rad] >= 0, or a fixed ``settle_time_s`` [s]."""

    band_factor: float = 1.5
    tail_fraction: float = 1.0 / 3.0
    min_band: float = 0.5
    settle_time_s: float | None = None

    def __post_init__(self):
        if not self.band_factor >= 1.0:
            raise ConfigError(f"band_factor must be >= 1, got {self.band_factor!r}.")
        if not 0.0 < self.tail_fraction < 1.0:
            raise ConfigError(f"tail_fraction must be in (0, 1), got {self.tail_fraction!r}.")
        if not self.min_band >= 0.0:
            raise ConfigError(f"min_band must be >= 0, got {self.min_band!r}.")
        if self.settle_time_s is not None and not (np.isfinite(self.settle_time_s) and self.settle_time_s >= 0):
            raise ConfigError(f"settle_time_s must be a time >= 0 s or None, got {self.settle_time_s!r}.")

    def settling_index(self, t: np.ndarray, *errors: np.ndarray) -> int:
        """Index of the first sample of the settled window."""
        if self.settle_time_s is not None:
            # An episode that ended before the window (off the path) is scored on its last sample.
            return min(int(np.searchsorted(t, self.settle_time_s - 1e-9)), len(t) - 1)
        n = len(t)
        tail = max(1, int(np.ceil(self.tail_fraction * n)))
        index = 0
        for e in errors:
            a = np.abs(e)
            band = max(self.band_factor * a[n - tail :].max(), self.min_band)
            outside = np.nonzero(a > band)[0]
            if len(outside):
                index = max(index, int(outside[-1]) + 1)
        return min(index, n - 1)


@dataclass(frozen=True)
class Metrics:
    """Metrics of one rollout; errors in the paper's units (dl: cm, dphi: 0.01 rad)."""

    settling_time_s: float
    dl_peak: float
    dl_peak_to_peak: float
    dphi_peak: float
    dphi_peak_to_peak: float
    dl_rms: float
    dphi_rms: float
    dl_rms_whole_run: float
    control_effort_rms: float
    control_rate_mean: float
    peak_slip_mps: float
    peak_slip_yaw: float
    solver_failures: int
    controller_time_ms_mean: float
    controller_time_ms_max: float
    q_mean: float = float("nan")
    solver_iterations_mean: float = float("nan")

    def to_dict(self) -> dict:
        return {k: (float(v) if isinstance(v, (float, np.floating)) else int(v)) for k, v in asdict(self).items()}


#: Column label, unit and paper term of every metric, for tables and the README.
METRIC_LABELS: dict[str, tuple[str, str]] = {
    "settling_time_s": ("settling time", "s"),
    "dl_peak": ("dl max fluctuation difference (peak |dl|)", "cm"),
    "dl_peak_to_peak": ("dl up-down peak difference (max-min)", "cm"),
    "dphi_peak": ("dphi max fluctuation difference (peak |dphi|)", "0.01 rad"),
    "dphi_peak_to_peak": ("dphi up-down peak difference (max-min)", "0.01 rad"),
    "dl_rms": ("dl RMS after settling", "cm"),
    "dphi_rms": ("dphi RMS after settling", "0.01 rad"),
    "dl_rms_whole_run": ("dl RMS whole run", "cm"),
    "control_effort_rms": ("wheel-speed command RMS", "rad/s"),
    "control_rate_mean": ("mean |delta u| per step", "rad/s"),
    "peak_slip_mps": ("peak translational slip", "m/s"),
    "peak_slip_yaw": ("peak yaw slip", "rad/s"),
    "solver_failures": ("solver failures", "steps"),
    "controller_time_ms_mean": ("controller time mean", "ms"),
    "controller_time_ms_max": ("controller time max", "ms"),
    "q_mean": ("weight ratio q mean (whole run)", "-"),
    "solver_iterations_mean": ("OSQP iterations per step mean", "-"),
}


def compute_metrics(
    t: np.ndarray,
    dl: np.ndarray,
    dl_signed: np.ndarray,
    dphi: np.ndarray,
    commands: np.ndarray,
    slip: np.ndarray,
    solver_ok: np.ndarray,
    controller_time_s: np.ndarray,
    rule: SettleRule = SettleRule(),
    *,
    q: np.ndarray | None = None,
    iterations: np.ndarray | None = None,
) -> Metrics:
    """Metrics of one rollout from its time series at the control period.

    Args:
        t: Sample times [s], (K+1,).
        dl, dl_signed, dphi: Eq. 29 errors at ``t``, (K+1,).
        commands: Applied wheel-speed commands [rad/s], (K, 4).
        slip: Slip twist at ``t`` [m/s, m/s, rad/s], (K+1, 3).
        solver_ok: Whether each step's solve succeeded, (K,).
        controller_time_s: Wall time of each control step [s], (K,).
        rule: When the error counts as settled.
        q, iterations: Weight ratio (NaN without one) and solver iterations per step, (K,).
    """
    i0 = rule.settling_index(t, dl, dphi)
    dl_s, dls_s, dphi_s = dl[i0:], dl_signed[i0:], dphi[i0:]
    commands = np.asarray(commands, dtype=float).reshape(-1, 4)
    du = np.diff(np.vstack([np.zeros((1, 4)), commands]), axis=0)
    ctime = np.asarray(controller_time_s, dtype=float)
    return Metrics(
        settling_time_s=float(t[i0]),
        dl_peak=float(np.max(np.abs(dl_s))),
        dl_peak_to_peak=float(np.ptp(dls_s)),
        dphi_peak=float(np.max(np.abs(dphi_s))),
        dphi_peak_to_peak=float(np.ptp(dphi_s)),
        dl_rms=float(np.sqrt(np.mean(dl_s**2))),
        dphi_rms=float(np.sqrt(np.mean(dphi_s**2))),
        dl_rms_whole_run=float(np.sqrt(np.mean(dl**2))),
        control_effort_rms=float(np.sqrt(np.mean(commands**2))) if len(commands) else 0.0,
        control_rate_mean=float(np.mean(np.abs(du))) if len(du) else 0.0,
        peak_slip_mps=float(np.max(np.hypot(slip[:, 0], slip[:, 1]))),
        peak_slip_yaw=float(np.max(np.abs(slip[:, 2]))),
        solver_failures=int(np.sum(~np.asarray(solver_ok, dtype=bool))),
        controller_time_ms_mean=float(1e3 * ctime.mean()) if len(ctime) else 0.0,
        controller_time_ms_max=float(1e3 * ctime.max()) if len(ctime) else 0.0,
        q_mean=_mean_of_finite(q),
        solver_iterations_mean=_mean_of_finite(iterations),
    )


def _mean_of_finite(values: np.ndarray | None) -> float:
    if values is None:
        return float("nan")
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if len(v) else float("nan")


def optimisation_ratio(baseline: float, candidate: float) -> float:
    """The paper's Eq. 32, P_or = (e_t - e_o) / e_t: e_t the fixed MPC's, e_o ANFIS-MPC's."""
    if baseline == 0.0:
        return float("nan")
    return (baseline - candidate) / baseline
