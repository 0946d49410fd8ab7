"""Job functions for the engine: what one worker does with one plain-value job.

A job function takes one picklable job and returns JSON values, so its
results can go into a :class:`~mecanum_sim.runs.store.ResultStore` and come back
identical on resume.
"""

from __future__ import annotations

__all__ = ["WALL_CLOCK_METRICS", "reproducible", "rollout_metrics"]

#: Metrics of :func:`rollout_metrics` that are wall-clock measurements: they differ
#: from run to run; every other metric is bit-identical for the same spec.
WALL_CLOCK_METRICS: tuple[str, ...] = ("controller_time_ms_mean", "controller_time_ms_max")


def rollout_metrics(spec) -> dict[str, float | int | str]:
    """Run one :class:`~mecanum_sim.runs.experiments.RolloutSpec` and return its metrics.

    Returns:
        :meth:`Metrics.to_dict` (the paper's metrics, in cm and 0.01 rad) plus
        ``termination_reason`` and ``end_time_s`` [s] of the episode.
    """
    from mecanum_sim.runs.experiments import run_spec

    result = run_spec(spec)
    return {
        **result.metrics.to_dict(),
        "termination_reason": result.termination_reason,
        "end_time_s": float(result.t[-1]),
    }


def reproducible(metrics: dict) -> dict:
    """``metrics`` without the :data:`WALL_CLOCK_METRICS` (what must match bit for bit across runs and engines)."""
    return {k: v for k, v in metrics.items() if k not in WALL_CLOCK_METRICS}
