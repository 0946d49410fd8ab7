"""Resource bounds checked before a run: a rollout that would not fit in a stated memory is refused up front.

A rollout keeps every control sample in memory (the runner's record of each
step, the MPC's per-sample tables over the prediction horizon) and a recording
adds its body frames (linear in the frame count: the trajectory is logged once,
a segment per frame). The per-unit sizes below were measured as peak RSS
differences of
``/usr/bin/time -f %M mecanum-sim rollout --backend kinematic --controller mpc ...``
over ``--duration`` 30-3000 s, ``--horizon`` 3-3000 and recorded against
unrecorded runs of 600-3000 s at 30 Hz (8.6-9.2 kB a frame; mujoco 4.1, numpy 2,
rerun-sdk 0.46), rounded up. At the defaults (30 Hz, T = 0.5 s, N_p = 15) a
recorded run may last up to ~3240 s (3000 s: 966 MB peak RSS measured, 947 MiB estimated).
"""

from __future__ import annotations

from mecanum_sim.errors import ConfigError

__all__ = ["MAX_CONTROL_PERIODS", "MEMORY_LIMIT_BYTES", "check_rollout_size", "check_scenario_size"]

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
            f"{MEMORY_LIMIT_BYTES / gib:g} GiB: lower --horizon or --duration, or record with a lower --frame-rate or --no-record"
        )


def check_scenario_size(args, frame_rate_hz: float | None) -> None:
    """:func:`check_rollout_size` for the scenario options of a command (``--duration``, ``--control-period``, ``--horizon``)."""
    from controllers import MPCConfig

    horizon = args.horizon if args.horizon is not None else MPCConfig().prediction_horizon
    check_rollout_size(args.duration, args.control_period, horizon, frame_rate_hz)
