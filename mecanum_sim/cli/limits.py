"""Bounds checked before a run: a whole number of control periods, and a size that fits in a stated memory.

A rollout keeps every control sample in memory (the runner's record of each
step, the MPC's per-sample tables over the prediction horizon) and a recording
adds its body frames (linear in the frame count). The per-unit sizes below are
peak-RSS differences of ``mecanum-sim rollout`` runs of different lengths,
horizons and frame counts, rounded up.
"""

from __future__ import annotations

import math

from mecanum_sim.errors import ConfigError

__all__ = [
    "MAX_CONTROL_PERIODS",
    "MEMORY_LIMIT_BYTES",
    "check_periods",
    "check_rollout_size",
    "check_scenario_size",
]

#: Most control periods (duration / control period) in one rollout: one hour at the paper's T = 0.5 s.
MAX_CONTROL_PERIODS = 7200
#: Most memory a rollout may need by the estimate below [B].
MEMORY_LIMIT_BYTES = 1 << 30

_PER_PERIOD_B = 5_000  # the runner's record of one control step (info dict, step report)
_PER_PERIOD_AND_HORIZON_B = 1_200  # the MPC's tables per reference sample and horizon step
_PER_FRAME_B = 9_500  # a recorded frame: its body poses in the env and the result, and in Rerun's columns


def check_rollout_size(duration_s: float, control_period_s: float, horizon: int, frame_rate_hz: float | None) -> None:
    """Raise :class:`ConfigError` if a rollout would exceed :data:`MAX_CONTROL_PERIODS` or :data:`MEMORY_LIMIT_BYTES`.

    Args:
        duration_s: Simulated time [s].
        control_period_s: Control period T [s].
        horizon: MPC prediction horizon N_p [control periods]; values < 1 are
            left to the MPC's own check.
        frame_rate_hz: Recorded frame rate [Hz], or None without a recording.
    """
    from mecanum_sim.runs.runner import REFERENCE_MARGIN_STEPS

    periods = duration_s / control_period_s
    if periods > MAX_CONTROL_PERIODS:
        raise ConfigError(
            f"--duration {duration_s:g} s at --control-period {control_period_s:g} s is {periods:.4g} control periods; "
            f"at most {MAX_CONTROL_PERIODS} (duration <= {MAX_CONTROL_PERIODS * control_period_s:g} s at this period), "
            "because a rollout keeps every control sample in memory"
        )
    tables = (periods + REFERENCE_MARGIN_STEPS) * max(horizon, 0) * _PER_PERIOD_AND_HORIZON_B
    frames = duration_s * frame_rate_hz * _PER_FRAME_B if frame_rate_hz else 0.0
    need = periods * _PER_PERIOD_B + tables + frames
    if need > MEMORY_LIMIT_BYTES:
        gib = 1 << 30
        raise ConfigError(
            f"this rollout would need about {need / gib:.3g} GiB of memory (MPC tables {tables / gib:.2g} GiB for "
            f"N_p = {horizon} over {periods:.0f} control periods, recording {frames / gib:.2g} GiB); at most "
            f"{MEMORY_LIMIT_BYTES / gib:g} GiB: lower --horizon or --duration, "
            "or record with a lower --frame-rate or --no-record"
        )


def check_periods(duration_s: float, control_period_s: float) -> None:
    """Raise :class:`ConfigError` unless ``duration_s`` is a whole number of control periods (naming the nearest)."""
    periods = duration_s / control_period_s
    whole = round(periods)
    if whole >= 1 and abs(periods - whole) <= 1e-9 * max(1.0, periods):
        return
    below, above = math.floor(periods), math.ceil(periods)
    valid = " or ".join(f"{n * control_period_s:g} s" for n in sorted({below, above}) if n >= 1)
    raise ConfigError(
        f"--duration {duration_s:g} s is not a multiple of the control period {control_period_s:g} s; valid: {valid} "
        "(an episode is a whole number of control periods)"
    )


def check_scenario_size(args, frame_rate_hz: float | None) -> None:
    """:func:`check_periods` and :func:`check_rollout_size` of a command's scenario options."""
    from controllers import MPCConfig

    check_periods(args.duration, args.control_period)
    horizon = args.horizon if args.horizon is not None else MPCConfig().prediction_horizon
    check_rollout_size(args.duration, args.control_period, horizon, frame_rate_hz)
